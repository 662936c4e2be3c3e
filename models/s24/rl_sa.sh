#!/bin/bash
# Session 24 (issue 16): RL from the shift-averaged shipped detector. Session 23 found that
# the plain detector's map depends on pixel parity (a 1-px shift kept 56% of its keypoints
# within 1 px); the rank reward compares peaks across frames, so that aliasing may have been
# noise in every earlier RL run. The shipped file (session 21's c_no_rl + shift_average on)
# starts both arms, which train with the averaged map:
#   sa_ent4:  the `ent4` RL recipe of models/s21/rl_cells.sh's c_ent4 (set-loo x4, entropy
#             x4, the cell-wise FAST weight ramping 10 -> 0 over the first 60 steps);
#   sa_no_rl: the same 600 steps x 16 sequences of the cell-wise FAST warm-up alone (control);
#   sa_ent1:  sa_ent4 with the reference's entropy weight (--entropy-scale 1), added after
#             sa_ent4's curves showed its visible fraction falling from 0.31 to 0.19 once the
#             FAST weight reached 0 (ARMS=sa_ent1).
# Both: 320x240, lr 1e-4 cosine to 1e-5, seed 0, frozen BN, one thread each.
#   WORK=/work/s24/rl SCENES=/work/s21/cells/scenes/train_all DESC_CACHE=/work/s21/cells/desc_cache \
#     INIT=<copy of models/traqpoint-s.tqp> nohup models/s24/rl_sa.sh > rl.log 2>&1 &
# SCENES: `scripts/train-scenes.sh DIR` (DIR/train_all). Resumes after a kill.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
bin="${BIN:-$root/build/bin/traqpoint}"
scenes="${SCENES:?SCENES: training scenes}"
init="${INIT:?INIT: the start model (a copy of the shipped file)}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
mkdir -p "$work/runs"
train() {  # arm flags...
  local arm="$1"; shift
  local out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 600 --batch 16 \
    --height 240 --width 320 --lr 1e-4 --lr-min 1e-5 --log-every 20 --ckpt-every 50 \
    --seed 0 --threads 1 --workers 1 --quiet --bn frozen --warmup-cells \
    ${DESC_CACHE:+--desc-cache "$DESC_CACHE"} "$@" $resume > "$out.log" 2>&1
}
pids=()
for arm in ${ARMS:-sa_ent4 sa_no_rl}; do
  case "$arm" in
    sa_ent4) train sa_ent4 --credit set-loo --set-samples 4 --entropy-scale 4 & ;;
    sa_no_rl) train sa_no_rl --supervised-only & ;;
    sa_ent1) train sa_ent1 --credit set-loo --set-samples 4 --entropy-scale 1 & ;;
    *) echo "unknown arm $arm" >&2; exit 2 ;;
  esac
  pids+=($!)
done
wait "${pids[@]}"
