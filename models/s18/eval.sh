#!/bin/bash
# Session 18: the evaluation sets, run once after the choice on validation data, for the new
# shipped file (models/traqpoint-s.tqp: models/s17's stage-1 continuation, 6000 more steps of
# the descriptor, with session 16's FAST-supervised detector unchanged) against the session-16
# file (git show 7343869:models/traqpoint-s.tqp), SIFT and ORB in the same commands: KITTI 00
# frames 100-119 (`eval vo`, `eval sfm`), graf1 -> graf3, the ScanNet sample, the demo.
#   WORK=/work/s18 SHARED=../shared/data models/s18/eval.sh
# (scripts/eval-sets.sh runs the commands.) NEW=FILE evaluates FILE as "shipped": after a later
# session replaced models/traqpoint-s.tqp, this session's file is git show 9a8efe0:models/traqpoint-s.tqp.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s18}"
old="$work/s16_shipped.tqp"
[ -f "$old" ] || { mkdir -p "$work" && git -C "$root" show 7343869:models/traqpoint-s.tqp > "$old"; }
TRAQPOINT_BIN="${BIN:-$root/build/bin/traqpoint}" bash "$root/scripts/eval-sets.sh" "$work/eval_sets" \
  "${SHARED:-$root/../shared/data}" "shipped=${NEW:-$root/models/traqpoint-s.tqp}" "s16=$old"
