#!/bin/bash
# Session 19: the evaluation sets, run once after the choice on validation data, for the new
# shipped file (models/traqpoint-s.tqp: session 18's file with its detector fine-tuned 1500
# more steps by models/s19/detector_sigma.sh's arm q_sig2; the descriptor is unchanged)
# against session 18's file (git show ece96b1:models/traqpoint-s.tqp), SIFT and ORB in the
# same commands (scripts/eval-sets.sh: KITTI 00 frames 100-119 VO and SfM, graf, ScanNet, demo).
#   WORK=/work/s19 SHARED=../shared/data models/s19/eval.sh
# NEW=FILE evaluates FILE as "shipped" (after a later session replaced the shipped file).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s19}"
old="$work/s18_shipped.tqp"
[ -f "$old" ] || { mkdir -p "$work" && git -C "$root" show ece96b1:models/traqpoint-s.tqp > "$old"; }
TRAQPOINT_BIN="${BIN:-$root/build/bin/traqpoint}" bash "$root/scripts/eval-sets.sh" "$work/eval_sets" \
  "${SHARED:-$root/../shared/data}" "shipped=${NEW:-$root/models/traqpoint-s.tqp}" "s18=$old"
