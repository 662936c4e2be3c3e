#!/bin/bash
# Session 21: validation of models/s21/stage1_deep.sh's two arms (deep, ctrl) beside the
# shipped file they both start from, on the validation data only: scripts/validate-stage1.sh
# (generated validation pairs, slambook2, aloe, the demo pairs; SIFT and ORB in the same
# commands) and `eval ablation` on its val640 scenes (VO, AKTL). Each model is a run folder
# for `eval ablation` with session 19's q_sig2 config (the labels; the detector is that run's).
#   WORK=/work/s21/deep SHARED=/work/shared/data models/s21/validate_deep.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/deep}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
val="$work/val"
specs=("shipped=$work/shipped.tqp")
for arm in deep ctrl; do
  [ -f "$work/runs/$arm/model.tqp" ] && specs+=("$arm=$work/runs/$arm/model.tqp")
done
runs=()
for spec in "${specs[@]}"; do
  run="$val/runs/${spec%%=*}"
  mkdir -p "$run"
  cp "$root/models/s19/runs/q_sig2/config.json" "$run/"
  ln -sf "${spec#*=}" "$run/model.tqp"
  runs+=("$run")
done
THREADS="${THREADS:-2}" TRAQPOINT_BIN="$bin" bash "$root/scripts/validate-stage1.sh" "$val" "$shared" "${specs[@]}"
[ -f "$val/ablation/summary.json" ] ||
  "$bin" eval ablation --runs "${runs[@]}" --scenes "$val/scenes/val640" --out "$val/ablation" \
    --threads "${THREADS:-2}" --quiet
