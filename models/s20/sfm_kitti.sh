#!/bin/bash
# Session 20: `eval sfm` on the KITTI evaluation frames, now with COLMAP on one thread (the new
# default, --colmap-threads 1), run twice, for the shipped file and SIFT. Session 19's two
# multi-threaded runs of one command gave 19/20 and then 14/20 registered images for this file.
# This measures the shipped file; no choice depends on it.
#   WORK=/work/s20 SHARED=../shared/data models/s20/sfm_kitti.sh   (about 6.5 min a run on 2 cores)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s20}"
bin="${BIN:-$root/build/bin/traqpoint}"
k="${SHARED:-$root/../shared/data}/kitti_00_100-119"
for i in 1 2; do
  [ -f "$work/sfm_kitti_$i/summary.json" ] ||
    "$bin" eval sfm --images "$k/images" --methods "shipped=$root/models/traqpoint-s.tqp,sift" \
      --max-keypoints 4096 --score-threshold 0 --threads 2 --out "$work/sfm_kitti_$i" --quiet
done
for i in 1 2; do grep -v '^|--' "$work/sfm_kitti_$i/summary.md"; done
