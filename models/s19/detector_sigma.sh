#!/bin/bash
# Session 19 (issues 15 and 16): is the detector's localisation limited by the FAST warm-up
# target's blur? The shipped detector (session 16: 3000 steps of FAST supervision at 320x240,
# the reference's sigma-2 target) repeats only 31% / 42% of its keypoints within 1 px on the
# demo's bridge / dragonfly pairs, against 52% / 59% for cv::FAST itself and 61% / 77% for SIFT.
# Two arms fine-tune the shipped file's detector with FAST supervision alone
# (--supervised-only, frozen BN after the first 10%), 1500 steps x 16 sequences at 640x480 on
# models/s13's 600 generated scenes, lr 1e-4 cosine to 1e-5, seed 0; --seq-len 2 because the
# FAST loss reads the reference frame only:
#   sig2: the reference's sigma 2 (the control: same budget, same resolution);
#   sig1: --warmup-sigma 1;
#   bce2, bce1: the same with the BCE warm-up loss (--warmup-bce: the paper's wording; the
#               reference uses MSE), which asks for probabilities near 1 at corners
#               (stopped at step 200 in session 19, see below);
#   q_sig2, q_sig1: sig2 and sig1 at 320x240, the shipped detector's training size (the same
#               scenes, resized by the loader). At 640x480 both arms lost pose AUC to the
#               shipped detector while their repeatability rose (models/s19/README.md);
#   q_bce2, q_bce1: the BCE pair at 320x240 (session 19's last runs).
# Then `eval ablation` on the validation scenes at 640x480 with every arm trained so far
# (eval/val: sig2 and sig1, the first pair run; eval/val_all: all arms).
#   SCENES=/work/s13/scenes/train_all VAL=/work/s14/scenes/val640 WORK=/work/s19/sigma \
#     ARMS="sig2 sig1" nohup models/s19/detector_sigma.sh > sigma.log 2>&1 &
#   ... ARMS="bce2 bce1" ... (the second pair, session 19)
# Rerun after a kill: each arm resumes from its checkpoint. The arms of ARMS train side by
# side (1 thread each).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s19/sigma}"
bin="${BIN:-$root/build/bin/traqpoint}"
scenes="${SCENES:?the 640x480 training scenes of models/s13 (make-scenes, see models/s17/stage1_more.sh)}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
init="$work/init.tqp"
# The session-18 shipped file (the arms' start; q_sig2 replaced it in session 19).
[ -f "$init" ] || git -C "$root" show ece96b1:models/traqpoint-s.tqp > "$init"
train() {  # arm height width flags...
  local arm="$1" height="$2" width="$3"; shift 3
  local out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 1500 --batch 16 \
    --seq-len 2 --height "$height" --width "$width" --lr 1e-4 --lr-min 1e-5 --log-every 50 \
    --ckpt-every 100 --seed 0 --threads "${THREADS:-1}" --workers 1 --quiet \
    --supervised-only --bn frozen "$@" $resume > "$out.log" 2>&1
}
pids=()
for arm in ${ARMS:-sig2 sig1}; do
  case "$arm" in
    sig2) train sig2 480 640 & ;;
    sig1) train sig1 480 640 --warmup-sigma 1 & ;;
    bce2) train bce2 480 640 --warmup-bce & ;;
    bce1) train bce1 480 640 --warmup-bce --warmup-sigma 1 & ;;
    q_sig2) train q_sig2 240 320 & ;;
    q_sig1) train q_sig1 240 320 --warmup-sigma 1 & ;;
    q_bce2) train q_bce2 240 320 --warmup-bce & ;;
    q_bce1) train q_bce1 240 320 --warmup-bce --warmup-sigma 1 & ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
[ -n "${VAL:-}" ] || exit 0
if [ ! -f "$work/eval/val/summary.json" ]; then
  "$bin" eval ablation --runs "$work/runs/sig2" "$work/runs/sig1" --scenes "$VAL" \
    --out "$work/eval/val" --quiet
fi
trained=()
for arm in sig2 sig1 bce2 bce1 q_sig2 q_sig1 q_bce2 q_bce1; do
  [ -f "$work/runs/$arm/model.tqp" ] && trained+=("$work/runs/$arm")
done
if [ "${#trained[@]}" -gt 2 ]; then
  rm -rf "$work/eval/val_all"
  "$bin" eval ablation --runs "${trained[@]}" --scenes "$VAL" --out "$work/eval/val_all" --quiet
fi
