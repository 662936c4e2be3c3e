#!/bin/bash
# Session 22 (issues 15 and 16): does the cell-wise FAST warm-up place points better when it
# trains at the evaluations' resolution? The shipped detector and every cell-wise warm-up so
# far trained at 320x240 and run at 640x480 (session 19 tried 640x480 with the MSE target
# only). The arm
#   c640_no_rl: models/s21/rl_cells.sh's control `c_no_rl` (the session-21 `cells` file + 600
#               steps x 16 sequences of the cell-wise FAST warm-up alone, lr 1e-4 cosine to
#               1e-5, seed 0, frozen BN after the first 10%) at 640x480 instead of 320x240.
#   WORK=/work/s21/cells nohup models/s22/detector_640.sh > c640.log 2>&1 &
# WORK: rl_cells.sh's folder (runs/cells/model.tqp and the scenes). Resumes after a kill.
# STEPS / ARM (default 600 / c640_no_rl): the same recipe for longer, e.g. session 22 started
#   STEPS=1800 ARM=c640_x3 WORK=/work/s21/cells nohup models/s22/detector_640.sh > c640_x3.log 2>&1 &
# near its end, for a later session to resume and validate (three times the 640x480 steps).
# Cost at 1 thread: the first 10% (BatchNorm in training mode, all five frames forward) took
# 13.5 s a step with three runs on 2 cores; the frozen-BN steps take 1.6-2.2 s alone.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/cells}"
bin="${BIN:-$root/build/bin/traqpoint}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
out="$work/runs/${ARM:-c640_no_rl}"
[ -f "$out/model.tqp" ] && exit 0
resume=""
[ -f "$out/checkpoint.pt" ] && resume="--resume"
"$bin" train-policy --data "${SCENES:-$work/scenes/train_all}" --init "$work/runs/cells/model.tqp" \
  --out "$out" --steps "${STEPS:-600}" --batch 16 --height 480 --width 640 --lr 1e-4 --lr-min 1e-5 \
  --log-every 20 --ckpt-every 50 --seed 0 --threads 1 --workers 1 --quiet --bn frozen \
  --warmup-cells --supervised-only $resume > "$out.log" 2>&1
