#!/bin/bash
# Session 22: validation (never the evaluation sets) of this session's files beside the
# shipped one: scripts/validate-stage1.sh (generated validation pairs, slambook2, aloe with the
# new detector/matcher split of `eval stereo`, the demo pairs; SIFT and ORB in the same
# commands), then `eval ablation` on its val640 scenes (VO, AKTL).
#   WORK=/work/s22/val SHARED=/work/shared/data models/s22/validate.sh NAME=MODEL ...
# e.g. shipped=models/traqpoint-s.tqp ctrl=/work/s21/deep/runs/ctrl/model.tqp
#      hom50=/work/s22/hom/runs/hom50/model.tqp c_ent4=/work/s21/cells/runs/c_ent4/model.tqp
# Each model becomes a run folder of `eval ablation` (WORK/runs/NAME) with the train-policy
# config.json beside its file, or else session 19's q_sig2 config (a stage-1 run's files keep
# that run's detector). VAL640: an existing copy of the val640 scenes (make-scenes seed 500),
# linked instead of made again. Then: models/s22/table.py WORK NAME ...
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:-/work/s22/val}" && cd "${WORK:-/work/s22/val}" && pwd)"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
if [ -n "${VAL640:-}" ] && [ ! -e "$work/scenes/val640" ]; then
  mkdir -p "$work/scenes" && ln -s "$(cd "$VAL640" && pwd)" "$work/scenes/val640"
fi
runs=()
for spec in "$@"; do
  name="${spec%%=*}" model="$(realpath "${spec#*=}")"
  run="$work/runs/$name"
  mkdir -p "$run"
  config="$(dirname "$model")/config.json"
  grep -q '"seq_len"' "$config" 2>/dev/null || config="$root/models/s19/runs/q_sig2/config.json"
  cp "$config" "$run/config.json"
  ln -sf "$model" "$run/model.tqp"
  runs+=("$run")
done
THREADS="${THREADS:-2}" TRAQPOINT_BIN="$bin" bash "$root/scripts/validate-stage1.sh" "$work" "$shared" "$@"
[ -f "$work/ablation/summary.json" ] ||
  "$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/val640" --out "$work/ablation" \
    --threads "${THREADS:-2}" --quiet
