#!/bin/bash
# Session 25: the edge test at extraction (DetectOptions::edge_ratio / edge_step, ours).
# 1. Two files with the session-24 shipped weights and r = 10 at steps 2 and 3 px;
# 2. validation (models/s22/validate.sh; never the evaluation sets) beside the session-24 table;
# 3. the evaluation sets once, for the choice and the file before it (scripts/eval-sets.sh).
#   START=<the session-24 shipped file: git show a7f4991:models/traqpoint-s.tqp > start.tqp>
#   WORK=/work/s25 SHARED=/work/shared/data VAL640=<val640 scenes> models/s25/edge.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:-/work/s25}" && cd "${WORK:-/work/s25}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
shared="${SHARED:-$root/../shared/data}"
start="${START:?the session-24 shipped file}"
for step in 2 3; do
  "$bin" set-detector "$start" --edge-ratio 10 --edge-step "$step" -o "$work/er10_d$step.tqp"
  THREADS=1 WORK="$work/val_d$step" SHARED="$shared" VAL640="${VAL640:-}" BIN="$bin" \
    "$root/models/s22/validate.sh" "er10_d$step=$work/er10_d$step.tqp"
done
python3 "$root/models/s22/table.py" "$work/val_d2" er10_d2 "$work/val_d3:er10_d3" \
  "${SHIPPED_VAL:-/work/s24/val}:shipped"
# The choice (step 3) and its start on the evaluation sets, SIFT and ORB in the same commands.
TRAQPOINT_BIN="$bin" THREADS=2 "$root/scripts/eval-sets.sh" "$work/eval" "$shared" \
  shipped="$start" edge="$work/er10_d3.tqp"
