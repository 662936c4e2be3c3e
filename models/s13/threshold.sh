#!/bin/bash
# Session 13: the dual-softmax threshold (--min-probability) of the shipped model, swept on the
# VALIDATION data (generated scenes at 640x480 seed 500, the slambook2 ch5 RGB-D pairs, the aloe
# stereo pair), plus the demo. Evaluation sets are run by `EVAL=1` once, for the report only.
#   WORK=/work/s13 SHARED=../shared/data models/s13/threshold.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s13}"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
model="$root/models/traqpoint-s.tqp"
t="${THREADS:-2}"
bash "$root/scripts/check-photos.sh" "$bin"
[ -f "$work/scenes/val640/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val640" --scenes 4 --frames 20 --seed 500 \
    --width 640 --height 480 --trajectories orbit forward pan --quiet
rgbd="$shared/slambook2_rgbd/ch5/rgbd"
/usr/bin/python3 "$root/scripts/rgbd-pose-pairs.py" "$rgbd" > "$work/slambook2_pairs.txt"
s="$shared/opencv_samples"
for p in ${THRESHOLDS:-0.01 0.02 0.03 0.04 0.05 0.1}; do
  o="$work/threshold/p$p"
  "$bin" eval pose --layout scenes --images "$work/scenes/val640" --methods "$model,sift,orb" \
    --out "$o/scenes" --threads "$t" --quiet --min-probability "$p"
  "$bin" eval pose --pairs "$work/slambook2_pairs.txt" --images "$rgbd/color" \
    --methods "$model,sift,orb" --out "$o/slambook2" --threads "$t" --quiet --min-probability "$p"
  "$bin" eval stereo --left "$s/aloeL.jpg" --right "$s/aloeR.jpg" --disparity "$s/aloeGT.png" \
    --resize 640 --methods "$model,sift" --out "$o/aloe" --threads "$t" --quiet --min-probability "$p"
  "$bin" demo --out "$o/demo" --threads "$t" --quiet --min-probability "$p"
  if [ -n "${EVAL:-}" ]; then
    k="$shared/kitti_00_100-119"
    "$bin" eval vo --layout kitti --images "$k/images" --poses "$k/KITTI_00_gt.txt" \
      --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 --methods "$model,sift,orb" \
      --out "$o/kitti" --threads "$t" --quiet --min-probability "$p"
    "$bin" eval homography --image0 "$s/graf1.png" --image1 "$s/graf3.png" \
      --homography "$s/H1to3p.xml" --methods "$model,sift,orb" --out "$o/graf" --threads "$t" \
      --quiet --min-probability "$p"
    "$bin" eval pose --pairs "$shared/scannet_sample/scannet_sample_pairs_with_gt.txt" \
      --images "$shared/scannet_sample/scannet_sample_images" --dataset scannet \
      --methods "$model,sift,orb" --out "$o/scannet" --threads "$t" --quiet --min-probability "$p"
  fi
  for f in "$o"/*/summary.md; do echo "== $p $(basename "$(dirname "$f")")"; grep -v '^|--' "$f"; done
  cat "$o/demo/summary.txt"
done
