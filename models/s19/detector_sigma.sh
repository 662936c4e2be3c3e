#!/bin/bash
# Session 19 (issues 15 and 16): is the detector's localisation limited by the FAST warm-up
# target's blur? The shipped detector (session 16: 3000 steps of FAST supervision at 320x240,
# the reference's sigma-2 target) repeats only 31% / 42% of its keypoints within 1 px on the
# demo's bridge / dragonfly pairs, against 52% / 59% for cv::FAST itself and 61% / 77% for SIFT.
# Two arms fine-tune the shipped file's detector with FAST supervision alone
# (--supervised-only, frozen BN after the first 10%), 3000 steps x 16 sequences at 640x480 on
# models/s13's 600 generated scenes, lr 1e-4 cosine to 1e-5, seed 0; --seq-len 2 because the
# FAST loss reads the reference frame only:
#   sig2: the reference's sigma 2 (the control: same budget, same resolution);
#   sig1: --warmup-sigma 1.
# Then `eval ablation` on the validation scenes at 640x480 with both runs.
#   SCENES=/work/s13/scenes/train_all VAL=/work/s14/scenes/val640 WORK=/work/s19/sigma \
#     nohup models/s19/detector_sigma.sh > sigma.log 2>&1 &
# Rerun after a kill: each arm resumes from its checkpoint. ARMS="sig1" trains one arm only.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s19/sigma}"
bin="${BIN:-$root/build/bin/traqpoint}"
scenes="${SCENES:?the 640x480 training scenes of models/s13 (make-scenes, see models/s17/stage1_more.sh)}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
init="$work/init.tqp"
[ -f "$init" ] || cp "$root/models/traqpoint-s.tqp" "$init"
train() {  # arm flags...
  local arm="$1"; shift
  local out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 3000 --batch 16 \
    --seq-len 2 --height 480 --width 640 --lr 1e-4 --lr-min 1e-5 --log-every 50 \
    --ckpt-every 100 --seed 0 --threads "${THREADS:-1}" --workers 1 --quiet \
    --supervised-only --bn frozen "$@" $resume > "$out.log" 2>&1
}
pids=()
for arm in ${ARMS:-sig2 sig1}; do
  case "$arm" in
    sig2) train sig2 & ;;
    sig1) train sig1 --warmup-sigma 1 & ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
[ -n "${ARMS:-}" ] && exit 0
if [ -n "${VAL:-}" ] && [ ! -f "$work/eval/val/summary.json" ]; then
  "$bin" eval ablation --runs "$work/runs/sig2" "$work/runs/sig1" --scenes "$VAL" \
    --out "$work/eval/val" --quiet
fi
