#!/bin/bash
# Session 28 (issue 15): SfM through COLMAP on KITTI 00 frames 100-119 at the tracking NMS
# radius, run once after models/s28/sfm_val.sh found R = 14 below R = 2 in reprojection error
# on both validation scenes (1.21-1.22 against 1.40-1.41 px; SIFT 0.40-1.07). The protocol of
# scripts/eval-sets.sh (4096 keypoints, score threshold 0, COLMAP on one thread), the shipped
# file at R = 2 and R = 14 with SIFT in each command. Reported, not used for any choice.
#   WORK=/work/s28/kitti_sfm SHARED=../shared/data models/s28/kitti_sfm.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
k="$shared/kitti_00_100-119"
for r in ${RADII:-2 14}; do
  [ -f "$work/sfm_r$r/summary.json" ] ||
    "$bin" eval sfm --images "$k/images" --methods "shipped=$root/models/traqpoint-s.tqp,sift" \
      --max-keypoints 4096 --score-threshold 0 --nms-radius "$r" --threads "${THREADS:-1}" \
      --out "$work/sfm_r$r" --quiet > /dev/null
  echo "== R = $r"
  grep -v '^|--' "$work/sfm_r$r/summary.md"
done
