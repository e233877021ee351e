#!/usr/bin/env bash
# Stage 6 of the 21-object run (docs/ycbv21_plan.md): 2,400 more new pile images, then 5,000 iterations
# from stage 5's weights. Resumable: rerun with RESUME=1 (generation skips when its split is complete).
set -euo pipefail
. /work/venv/bin/activate
export MUJOCO_GL=egl T6D_MODELS_DIR=/work/shared/ycb MENAGERIE_ROOT=/work/shared/menagerie
cd /work/main
R=/work/runs/y21
t() { local s=$(date +%s); "$@"; echo "TIME $(( $(date +%s) - s )) s: $*"; }
if [ ! -e $R/piles_e/DONE ]; then
  OMP_NUM_THREADS=1 t t6d generate --mode bench --scene clutter --objects all --out $R/piles_e \
    --split train_piles_e --scenes 600 --images-per-scene 4 --seed 217 --workers 1
  touch $R/piles_e/DONE
fi
ln -sfn ../piles_e/train_piles_e $R/data/train_piles_e
t t6d train --preset cpu --data $R/data --out $R/train_s6 \
  --train-split train_synt,train_piles_b,train_piles,train_synt2,train_piles_c,train_piles_d,train_piles_e \
  --val-split test --threads ${THREADS:-2} --init-model checkpoints/ycbv21/stage5/model.safetensors \
  --config checkpoints/ycbv21/stage6/stage6.json ${RESUME:+--resume}
