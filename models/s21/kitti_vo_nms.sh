#!/bin/bash
# Session 21: the one evaluation-set run of the NMS radius, made after the choice on the
# validation VO (models/s21/nms.sh: val640 AKTL and ATE best at R = 4): `eval vo` on KITTI 00
# frames 100-119 with the shipped file at R = 2 (the default) and R = 4, SIFT and ORB in both
# commands (the flag does not touch them). Reported, not used for any choice.
#   WORK=/work/s21/kitti SHARED=/work/shared/data models/s21/kitti_vo_nms.sh
# RADII picks the radii (session 28: RADII="2 14", the tracking radius chosen on the smooth
# validation scenes by models/s28/sparse_sweep.sh).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/kitti}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
k="$shared/kitti_00_100-119"
for r in ${RADII:-2 4}; do
  [ -f "$work/vo_r$r/summary.json" ] ||
    "$bin" eval vo --layout kitti --images "$k/images" --poses "$k/KITTI_00_gt.txt" \
      --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 \
      --methods "shipped=$root/models/traqpoint-s.tqp,sift,orb" --nms-radius "$r" \
      --out "$work/vo_r$r" --threads "${THREADS:-1}" --quiet > /dev/null
  echo "== R = $r"
  grep -v '^|--' "$work/vo_r$r/summary.md"
done
