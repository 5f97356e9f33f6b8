#!/usr/bin/env bash
# The exact sequence that produced models/ikmr_g1*.{safetensors,json} and docs/evaluation/ (dev script:
# reads the real clips in ../shared/motions). Every step resumes when rerun. WORK holds the data.
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate 2>/dev/null || true
WORK=${WORK:-/work/data}
SHARED=../shared/motions
ikmr synth "$WORK/synth_train" --clips 240 --minutes 40 --seed 1 --no-progress
ikmr pairs "$SHARED/amass_like" "$WORK/pairs_v1" --workers 2
ikmr pairs "$WORK/synth_train" "$WORK/pairs_v1" --workers 2
ikmr train "$WORK/pairs_v1" "$WORK/run_v1" --minutes 40 --steps 100000 --holdout scripts/holdout.txt \
    --name ikmr_g1_pretrain
cp "$WORK/run_v1/ikmr_g1_pretrain".{safetensors,json} models/
ikmr finetune models/ikmr_g1_pretrain.safetensors "$WORK/pairs_v1" "$WORK/ft_v1" --workers 2 \
    --minutes 12 --name ikmr_g1_finetune
cp "$WORK/ft_v1/ikmr_g1_finetune".{safetensors,json} models/
# The default (models/ikmr_g1.*) links to whichever of the two is better on the held-out clips.
ikmr eval models/ikmr_g1_pretrain.safetensors models/ikmr_g1_finetune.safetensors \
    --data "$SHARED/amass_like" --clips scripts/holdout.txt --out docs/evaluation --cache "$WORK/eval_cache"
ikmr synth "$WORK/synth_heldout" --clips 24 --minutes 4 --seed 2 --no-progress
ikmr eval models/ikmr_g1_pretrain.safetensors models/ikmr_g1_finetune.safetensors \
    --data "$WORK/synth_heldout" --out docs/evaluation_synth --noise 0,0.05 --cache "$WORK/eval_cache"
python scripts/ablation.py "$WORK/pairs_v1" "$WORK/ablation_steps" --steps 2000
