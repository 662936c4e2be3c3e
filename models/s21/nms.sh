#!/bin/bash
# Session 21: the NMS window radius at inference (`--nms-radius R`, the reference's 2), on the
# validation data only. For each R in RADII: scripts/validate-stage1.sh with
# EVAL_FLAGS="--nms-radius R" (generated validation pairs, slambook2, aloe, the demo pairs;
# SIFT and ORB in the same commands, unaffected by the flag), models/s19/repeatability.py is
# not run (it extracts through the Python module at its own settings), and `eval ablation`
# on the generated validation scenes (VO, AKTL) with the same radius.
#   WORK=/work/s21/nms SHARED=/work/shared/data RADII="2 3 4" models/s21/nms.sh [NAME=MODEL ...]
# Without NAME=MODEL arguments the shipped file is the one model. Tables: WORK/r$R/...
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/nms}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
threads="${THREADS:-1}"
specs=("$@")
[ ${#specs[@]} -gt 0 ] || specs=("shipped=$root/models/traqpoint-s.tqp")
# Each model as a run folder for `eval ablation` (config from session 19's q_sig2 run: the
# labels only; the model file is the one given).
runs=()
for spec in "${specs[@]}"; do
  run="$work/runs/${spec%%=*}"
  mkdir -p "$run"
  [ -f "$run/config.json" ] || cp "$root/models/s19/runs/q_sig2/config.json" "$run/"
  ln -sf "$(realpath "${spec#*=}")" "$run/model.tqp"
  runs+=("$run")
done
mkdir -p "$work/scenes"
for r in ${RADII:-2 3 4}; do
  val="$work/r$r"
  mkdir -p "$val/scenes"
  # one copy of the validation scenes for every radius (made by the first call)
  [ -e "$val/scenes/val640" ] || ln -s "$work/scenes/val640" "$val/scenes/val640"
  if [ ! -f "$work/scenes/val640/manifest.json" ]; then
    rm -f "$val/scenes/val640"
    "$bin" make-scenes --out "$work/scenes/val640" --scenes 4 --frames 20 --seed 500 \
      --width 640 --height 480 --trajectories orbit forward pan --quiet
    ln -s "$work/scenes/val640" "$val/scenes/val640"
  fi
  THREADS="$threads" TRAQPOINT_BIN="$bin" EVAL_FLAGS="--nms-radius $r" \
    bash "$root/scripts/validate-stage1.sh" "$val" "$shared" "${specs[@]}"
  [ -f "$val/ablation/summary.json" ] ||
    "$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/val640" --nms-radius "$r" \
      --out "$val/ablation" --threads "$threads" --quiet
done
