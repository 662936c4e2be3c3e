#!/bin/bash
# Session 28 (issue 15): the one evaluation-set run of the tracking NMS radius, made after the
# choice on validation (models/s28/sparse_sweep.sh on the smooth 80-frame validation scenes;
# the rule, fixed before looking at KITTI: the smallest radius whose validation AKTL is
# >= 1.2x SIFT's with an ATE no worse than SIFT's, which gave R = 14). `eval vo` on KITTI 00
# frames 100-119 with the shipped file at R = 2 (the default) and R = 14, SIFT and ORB in both
# commands (the flag does not touch them). Reported, not used for any choice.
#   WORK=/work/s28/kitti SHARED=../shared/data models/s28/kitti_vo.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
k="$shared/kitti_00_100-119"
for r in ${RADII:-2 14}; do
  [ -f "$work/vo_r$r/summary.json" ] ||
    "$bin" eval vo --layout kitti --images "$k/images" --poses "$k/KITTI_00_gt.txt" \
      --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 \
      --methods "shipped=$root/models/traqpoint-s.tqp,sift,orb" --nms-radius "$r" \
      --out "$work/vo_r$r" --threads "${THREADS:-1}" --quiet > /dev/null
  echo "== R = $r"
  grep -v '^|--' "$work/vo_r$r/summary.md"
done
