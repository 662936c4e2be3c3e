#!/bin/bash
# Session 20 (issues 15 and 16): does the detector place points better when the FAST warm-up
# asks for the exact pixel, or only for corners that the scene's geometry shows FAST finds
# again? Session 19 measured that the shipped detector repeats 32% of its bridge keypoints
# within 1 px (cv::FAST itself 50%, SIFT 61%), and that a sharper blur (sigma 1) does not fix
# that. Three arms, each the control of session 19 (`q_sig2`, the shipped detector: session
# 18's file + 1500 steps x 16 sequences of FAST supervision at 320x240, frozen BN after the
# first 10%, seq-len 2, lr 1e-4 cosine to 1e-5, seed 0, on models/s13's 600 generated scenes)
# with one change of the warm-up:
#   cells:     --warmup-cells (a softmax over each 8x8 cell's 64 pixels plus "no corner",
#              after SuperPoint, instead of the MSE to the sigma-2 blurred FAST map);
#   rep:       --warmup-repeat-radius 1 (the MSE map of only the FAST corners that FAST finds
#              again within 1 px in the sequence's other frame, where depth and pose put
#              them in view);
#   cells_rep: both;
#   mix003, mix01, mix03 (the second round): the reference's MSE plus 0.003 / 0.01 / 0.03 x
#              the cell-wise loss (--warmup-cells-mix). In the first round `cells` gained
#              repeatability and match precision but lost pose AUC, as sigma 1 did in
#              session 19; at 0.01 the two terms' gradients at a corner are of one size.
#   WORK=/work/s20/cells ARMS="cells rep cells_rep" nohup models/s20/detector_cells.sh > cells.log 2>&1 &
# SCENES: an existing copy of models/s13's 640x480 training scenes (folders a and b); else
# they are made under WORK/scenes/train_all by scripts/train-scenes.sh (about 11 min).
# Rerun after a kill: each arm resumes from its checkpoint. The arms of ARMS train side by
# side (1 thread each): 1500 steps took 25 min of wall time for three arms on 2 cores.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s20/cells}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
scenes="${SCENES:-$work/scenes/train_all}"
bash "$root/scripts/train-scenes.sh" "$scenes" "$bin"
init="$work/init.tqp"
# Session 18's shipped file: the start of session 19's q_sig2 (today's shipped file).
[ -f "$init" ] || git -C "$root" show ece96b1:models/traqpoint-s.tqp > "$init"
train() {  # arm flags...
  local arm="$1"; shift
  local out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 1500 --batch 16 \
    --seq-len 2 --height 240 --width 320 --lr 1e-4 --lr-min 1e-5 --log-every 50 \
    --ckpt-every 100 --seed 0 --threads "${THREADS:-1}" --workers 1 --quiet \
    --supervised-only --bn frozen "$@" $resume > "$out.log" 2>&1
}
pids=()
for arm in ${ARMS:-cells rep cells_rep}; do
  case "$arm" in
    cells) train cells --warmup-cells & ;;
    rep) train rep --warmup-repeat-radius 1 & ;;
    cells_rep) train cells_rep --warmup-cells --warmup-repeat-radius 1 & ;;
    mix003) train mix003 --warmup-cells-mix 0.003 & ;;
    mix01) train mix01 --warmup-cells-mix 0.01 & ;;
    mix03) train mix03 --warmup-cells-mix 0.03 & ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
