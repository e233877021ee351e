#!/usr/bin/env bash
# Stage 2 of the 21-object run (docs/ycbv21_plan.md); resumable: rerun with RESUME=1.
set -euo pipefail
. /work/venv/bin/activate
export MUJOCO_GL=egl T6D_MODELS_DIR=/work/shared/ycb MENAGERIE_ROOT=/work/shared/menagerie
cd /work/main
s=$(date +%s)
t6d train --preset cpu --data /work/runs/y21/data --out /work/runs/y21/train_s2 \
  --train-split train_synt,train_piles_b,train_piles,train_synt2 \
  --val-split test --threads ${THREADS:-2} --init-model checkpoints/ycbv21/stage1/model.safetensors \
  --config /work/runs/y21/stage2.json ${RESUME:+--resume}
echo "TRAIN TIME $(( $(date +%s) - s )) s"
