#!/usr/bin/env bash
# Makes the shipped checkpoints models/ikmr_g1_v2 (the default, models/ikmr_g1) and models/ikmr_g1_v3, and
# docs/evaluation/: the exact sequence, from the real clips in ../shared/motions. Every step resumes when
# rerun; WORK holds the data. models/ikmr_g1_v1 (rotation features, kept for comparison) came from the
# synthetic corpus and the AMASS-layout clips by ikmr 0.1.0's earlier sequence (in git history).
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate 2>/dev/null || true
WORK=${WORK:-/work/data}
SHARED=$(cd ../shared/motions && pwd)
# Every real source kind under one root, so that pair ids name their source (<folder>__<file stem>) and
# scripts/holdout.txt can hold out whole subjects and performers across every encoding.
mkdir -p "$WORK/real"
for kind in amass_like cmu_bvh cmu_asf_amc cmu_cc3_bvh reactidle_bvh; do ln -sfn "$SHARED/$kind" "$WORK/real/$kind"; done
ikmr pairs "$WORK/real" "$WORK/pairs_v2" --workers 2
ikmr synth "$WORK/synth_train" --clips 240 --minutes 40 --seed 1 --no-progress
ikmr pairs "$WORK/synth_train" "$WORK/pairs_v2" --workers 2
# Position features, mirror and body-proportion augmentation, root-noise copies, the end-effector loss
# (the defaults of PretrainConfig). One torch thread: on the 2-core machine the other core did the rest.
OMP_NUM_THREADS=1 ikmr train "$WORK/pairs_v2" "$WORK/run_v2" --minutes "${TRAIN_MINUTES:-75}" --steps 100000 \
    --holdout scripts/holdout.txt --name ikmr_g1_v2
cp "$WORK/run_v2/ikmr_g1_v2".{safetensors,json} models/
ln -sfn ikmr_g1_v2.safetensors models/ikmr_g1.safetensors
ln -sfn ikmr_g1_v2.json models/ikmr_g1.json
# Physics-informed finetuning of D_B on the dynamics filter's outputs of v2's retargets of the training
# clips (curated by residual and deviation): models/ikmr_g1_v3, compared with its parent below.
ikmr finetune models/ikmr_g1_v2.safetensors "$WORK/pairs_v2" "$WORK/ft_filter" --workers 2 --steps 1500 \
    --name ikmr_g1_v3
cp "$WORK/ft_filter/ikmr_g1_v3".{safetensors,json} models/
# The held-out clips of every source kind, as links, for ikmr eval (the same patterns as the hold-out).
python scripts/heldout_tree.py "$SHARED" "$WORK/heldout"
ikmr eval models/ikmr_g1_v1.safetensors models/ikmr_g1_v2.safetensors models/ikmr_g1_v3.safetensors \
    --data "$WORK/heldout" --out docs/evaluation --noise 0,0.01,0.02,0.05,0.1 --seed 0 --unrefined \
    --cache "$WORK/eval_cache"
# Dynamic feasibility of the default output and of the IK teacher, before and after ikmr filter.
ikmr convert "$WORK/heldout" "$WORK/ho/ikmr" && ikmr convert "$WORK/heldout" "$WORK/ho/ik" --method ik
ikmr filter "$WORK/ho/ikmr" "$WORK/ho/ikmr_f" --workers 2 && ikmr filter "$WORK/ho/ik" "$WORK/ho/ik_f" --workers 2
python scripts/dynamics_report.py ikmr="$WORK/ho/ikmr" ik="$WORK/ho/ik" \
    ikmr_f="$WORK/ho/ikmr_f:ikmr" ik_f="$WORK/ho/ik_f:ik"
