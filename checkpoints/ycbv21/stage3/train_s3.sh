#!/usr/bin/env bash
# Stage 3 of the 21-object run (docs/ycbv21_plan.md); resumable: rerun with RESUME=1.
set -euo pipefail
. /work/venv/bin/activate
export MUJOCO_GL=egl T6D_MODELS_DIR=/work/shared/ycb MENAGERIE_ROOT=/work/shared/menagerie
cd /work/main
s=$(date +%s)
t6d train --preset cpu --data /work/runs/y21/data --out /work/runs/y21/train_s3 \
  --train-split train_synt,train_piles_b,train_piles,train_synt2 \
  --val-split test --threads ${THREADS:-2} --init-model checkpoints/ycbv21/stage2/model.safetensors \
  --config checkpoints/ycbv21/stage3/stage3.json ${RESUME:+--resume}
echo "TRAIN TIME $(( $(date +%s) - s )) s"
