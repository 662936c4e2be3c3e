#!/bin/bash
# Session 23 (issues 15 and 16): the detector trained with its logits averaged over the 1-px
# shifts of the input (DetectorConfig::shift_average, `traqpoint set-detector`). Shifting an
# aloe crop by 1 or 3 px kept 56% of the shipped detector's top-512 keypoints within 1 px and
# a 2 or 4 px shift 88-89%: the stride-2 pooling after the full-resolution block makes the map
# depend on pixel parity. Averaging at extraction alone lifts aloe but costs the generated
# pairs (models/s23/val/). Here the warm-up trains the averaged map itself.
#   c_sa: session 21's `c_no_rl` recipe (the `cells` file + 600 steps x 16 sequences of the
#         cell-wise FAST warm-up alone at 320x240, lr 1e-4 cosine to 1e-5, seed 0, frozen BN
#         after the first 10%) from `cells` with shift_average on. Controls: c_no_rl itself,
#         and c_no_rl with shift_average switched on after training.
#   WORK=/work/s21/cells BIN=/work/s23/bin/traqpoint_sa nohup models/s23/detector_sa.sh > sa.log 2>&1 &
# WORK: rl_cells.sh's folder (runs/cells/model.tqp and the scenes). Resumes after a kill.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/cells}"
bin="${BIN:-$root/build/bin/traqpoint}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
init="$work/runs/cells_sa.tqp"
[ -f "$init" ] || "$bin" set-detector "$work/runs/cells/model.tqp" --shift-average on -o "$init"
[ -f "$work/runs/c_no_rl_sa.tqp" ] ||
  "$bin" set-detector "$work/runs/c_no_rl/model.tqp" --shift-average on -o "$work/runs/c_no_rl_sa.tqp"
out="$work/runs/${ARM:-c_sa}"
[ -f "$out/model.tqp" ] && exit 0
resume=""
[ -f "$out/checkpoint.pt" ] && resume="--resume"
"$bin" train-policy --data "${SCENES:-$work/scenes/train_all}" --init "$init" --out "$out" \
  --steps "${STEPS:-600}" --batch 16 --height 240 --width 320 --lr 1e-4 --lr-min 1e-5 \
  --log-every 20 --ckpt-every 50 --seed 0 --threads 1 --workers 1 --quiet --bn frozen \
  --warmup-cells --supervised-only $resume > "$out.log" 2>&1
