#!/bin/bash
# Session 25 (issue 16): the rank term without the descriptor check. Session 24's diagnostic
# (models/s24/reward_diag.sh) found 46% of the sampled (point, frame) pairs in view and only
# 17% visible: under the reference's gate the detector's own term (the rank) is 0 on the ~63%
# of in-view pairs where the frozen descriptor fails, however repeatable the point.
#   sa_gate4:     session 24's sa_ent4 recipe (set-loo x4, entropy x4, the cell-wise FAST
#                 weight 10 -> 0 over the first 60 steps) with --rank-gate in-view;
#   sa_gate4_p10: the same with a 10 px rank patch (--rank-patch 10; the default is 30 px at
#                 240 px), added after sa_gate4 gained 3-px repeatability but lost 1-px
#                 placement (ARMS=sa_gate4_p10);
#   sa_gate4_p10_s1, _s2: the same with seeds 1 and 2 (started at the end of session 25,
#                 to be validated by the next session; ARMS="sa_gate4_p10_s1 sa_gate4_p10_s2",
#                 which run in parallel).
# Its control and its visible-gate twin are session 24's sa_no_rl and sa_ent4 (same start,
# steps, batch, seed, scenes and descriptor cache): models/s24/runs.
#   WORK=/work/s25/rl SCENES=/work/s21/cells/scenes/train_all DESC_CACHE=/work/s21/cells/desc_cache \
#     INIT=<session-24 shipped file: git show a7f4991:models/traqpoint-s.tqp> \
#     nohup models/s25/rl_gate.sh > rl.log 2>&1 &
# Resumes after a kill.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
bin="${BIN:-$root/build/bin/traqpoint}"
scenes="${SCENES:?SCENES: training scenes}"
init="${INIT:?INIT: the start model}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
mkdir -p "$work/runs"
train() {  # arm seed flags...
  local arm="$1" seed="$2"; shift 2
  local out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 600 --batch 16 \
    --height 240 --width 320 --lr 1e-4 --lr-min 1e-5 --log-every 20 --ckpt-every 50 \
    --seed "$seed" --threads 1 --workers 1 --quiet --bn frozen --warmup-cells \
    ${DESC_CACHE:+--desc-cache "$DESC_CACHE"} \
    --credit set-loo --set-samples 4 --entropy-scale 4 --rank-gate in-view "$@" $resume \
    > "$out.log" 2>&1
}
pids=()
for arm in ${ARMS:-sa_gate4}; do
  case "$arm" in
    sa_gate4) train sa_gate4 0 & ;;
    sa_gate4_p10) train sa_gate4_p10 0 --rank-patch 10 & ;;
    sa_gate4_p10_s1) train sa_gate4_p10_s1 1 --rank-patch 10 & ;;
    sa_gate4_p10_s2) train sa_gate4_p10_s2 2 --rank-patch 10 & ;;
    *) echo "unknown arm $arm" >&2; exit 2 ;;
  esac
  pids+=($!)
done
wait "${pids[@]}"
