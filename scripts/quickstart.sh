#!/usr/bin/env bash
# Set up .venv, then run the main job on the bundled default data with the shipped checkpoint:
# synthesise the default motion set (deterministic, AMASS layout), convert it to G1 trajectories
# (native NPZ + MCAP + BeyondMimic NPZ), and validate the results in MuJoCo.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
. .venv/bin/activate
OUT=${1:-quickstart}
ikmr synth "$OUT/data" --clips 24 --seed 0
ikmr convert "$OUT/data" "$OUT/g1" --format npz,mcap,beyondmimic
ikmr validate "$OUT/g1" || echo "(validate reports the clips that fail a feasibility check; see above)"
echo "done: trajectories in $OUT/g1 (manifest: $OUT/g1/manifest.jsonl)"
