#!/bin/bash
# Session 26 (issue 16 item 5): Table 6 with three seeds on session 25's best stage-2 recipe
# (models/s25/rl_gate.sh's sa_gate4_p10), every run from the same start and descriptor:
#   full:     set-loo x4, entropy x4, the cell-wise FAST weight 10 -> 0 over the first 60
#             steps, the rank term on every in-view pair (--rank-gate in-view), 10 px rank patch;
#   no_rl:    the same 600 steps x 16 sequences of the cell-wise FAST warm-up alone;
#   pairwise: full with 2-frame sequences (--seq-len 2);
#   match:    full with the match reward (--reward match; it has no rank term, so no rank gate
#             or rank patch).
# Table 6's other rows, one seed each (session 27: VARIANTS="no_rank no_dist seq3 seq7 n128
# n512" SEEDS=0): full without the rank term (so no gate or patch), without the distinctiveness
# term, with 3- or 7-frame sequences, with 128 or 512 sampled points.
# 600 steps x 16 sequences at 320x240, lr 1e-4 cosine to 1e-5, frozen BN, seeds 0 1 2, one
# thread each, PARALLEL (2) at once. INIT: the session-24 shipped file (a7f4991), the start
# of models/s24 and models/s25's runs. REUSE="name=run_folder ..." links finished runs of the
# same recipe and seed instead of training them again (session 26 used
# full_s0..2 = models/s25's sa_gate4_p10, _s1, _s2 and no_rl_s0 = models/s24's sa_no_rl).
# Then scripts/eval-table6.sh: held-out scenes made here (seed 1000, 6 scenes x 20 frames at
# 640x480, never used for a choice), KITTI 00 100-119 and the ScanNet sample with SHARED.
#   WORK=/work/s26/t6 SCENES=/work/s21/cells/scenes/train_all DESC_CACHE=/work/s21/cells/desc_cache \
#     INIT=<git show a7f4991:models/traqpoint-s.tqp> SHARED=../shared/data \
#     nohup models/s26/table6.sh > t6.log 2>&1 &
# Resumes after a kill. TRAIN_ONLY=1 stops before the evaluation; VARIANTS, SEEDS narrow it.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
bin="${BIN:-$root/build/bin/traqpoint}"
scenes="${SCENES:?SCENES: training scenes}"
init="${INIT:?INIT: the start model}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
mkdir -p "$work/runs"
for pair in ${REUSE:-}; do
  name="${pair%%=*}" dir="${pair#*=}"
  [ -e "$work/runs/$name" ] || ln -s "$(cd "$dir" && pwd)" "$work/runs/$name"
done
rl="--credit set-loo --set-samples 4 --entropy-scale 4"
flags_of() {
  case "$1" in
    full) echo "$rl --rank-gate in-view --rank-patch 10" ;;
    no_rl) echo "--supervised-only" ;;
    pairwise) echo "$rl --rank-gate in-view --rank-patch 10 --seq-len 2" ;;
    match) echo "$rl --reward match" ;;
    # Table 6's other rows (issue 16 item 5, one seed each; session 27): full with one change.
    no_rank) echo "$rl --no-rank-reward" ;;
    no_dist) echo "$rl --rank-gate in-view --rank-patch 10 --no-dist-reward" ;;
    seq3 | seq7) echo "$rl --rank-gate in-view --rank-patch 10 --seq-len ${1#seq}" ;;
    n128 | n512) echo "$rl --rank-gate in-view --rank-patch 10 --num-samples ${1#n}" ;;
    *) echo "unknown variant $1" >&2; return 1 ;;
  esac
}
train() {  # name seed flags...
  local name="$1" seed="$2"; shift 2
  local out="$work/runs/$name"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 600 --batch 16 \
    --height 240 --width 320 --lr 1e-4 --lr-min 1e-5 --log-every 20 --ckpt-every 50 \
    --seed "$seed" --threads 1 --workers 1 --quiet --bn frozen --warmup-cells \
    ${DESC_CACHE:+--desc-cache "$DESC_CACHE"} "$@" $resume > "$out.log" 2>&1 ||
    { echo "error: $name failed: $out.log" >&2; return 1; }
}
variants="${VARIANTS:-full no_rl pairwise match}"
seeds="${SEEDS:-0 1 2}"
running=0 names=()
for v in $variants; do
  flags="$(flags_of "$v")"
  for seed in $seeds; do
    names+=("${v}_s$seed")
    [ -f "$work/runs/${v}_s$seed/model.tqp" ] && continue
    # shellcheck disable=SC2086
    train "${v}_s$seed" "$seed" $flags &
    running=$((running + 1))
    if [ "$running" -ge "${PARALLEL:-2}" ]; then wait -n; running=$((running - 1)); fi
  done
done
wait
[ "${TRAIN_ONLY:-0}" = 1 ] && { echo "training done: $work/runs"; exit 0; }
heldout="$work/scenes/heldout640"
[ -f "$heldout/manifest.json" ] ||
  "$bin" make-scenes --out "$heldout" --scenes 6 --frames 20 --seed 1000 --width 640 \
    --height 480 --trajectories orbit forward pan --quiet
runs=()
for n in "${names[@]}"; do runs+=("$work/runs/$n"); done
TRAQPOINT_BIN="$bin" bash "$root/scripts/eval-table6.sh" "$work/eval" "$heldout" \
  ${SHARED:+"$SHARED"} -- "${runs[@]}"
