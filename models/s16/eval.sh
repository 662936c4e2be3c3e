#!/bin/bash
# Session 16: the evaluation sets, run once after the choice on validation data, for the new
# shipped file (models/traqpoint-s.tqp: the session-14 descriptor with the detector of
# models/s16/long_stage2.sh's `no_rl` run, 3000 steps of FAST supervision) against the
# session-14 file (git show a6ba8b5:models/traqpoint-s.tqp), SIFT and ORB in the same commands:
# KITTI 00 frames 100-119 (`eval vo`, `eval sfm`), graf1 -> graf3, the ScanNet sample, the demo.
#   WORK=/work/s16 SHARED=../shared/data models/s16/eval.sh
# (scripts/eval-sets.sh runs the commands.) NEW=FILE evaluates FILE as "shipped": after a later
# session replaced models/traqpoint-s.tqp, this session's file is git show 4b3129d:models/traqpoint-s.tqp.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s16}"
old="$work/s14_shipped.tqp"
[ -f "$old" ] || { mkdir -p "$work" && git -C "$root" show a6ba8b5:models/traqpoint-s.tqp > "$old"; }
TRAQPOINT_BIN="${BIN:-$root/build/bin/traqpoint}" bash "$root/scripts/eval-sets.sh" "$work/eval_sets" \
  "${SHARED:-$root/../shared/data}" "shipped=${NEW:-$root/models/traqpoint-s.tqp}" "s14=$old"
