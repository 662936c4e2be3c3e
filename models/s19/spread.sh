#!/bin/bash
# Session 19: how much the two evaluation figures that the new file meets (KITTI ATE, graf's
# corner error) move with the keypoint budget alone, for the new file and session 18's. Run
# after the choice, to report the noise, never to choose.
#   WORK=/work/s19 SHARED=../shared/data models/s19/spread.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s19}"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
old="$work/s18_shipped.tqp"
[ -f "$old" ] || git -C "$root" show ece96b1:models/traqpoint-s.tqp > "$old"
m="shipped=${NEW:-$root/models/traqpoint-s.tqp},s18=$old"
k="$shared/kitti_00_100-119"
s="$shared/opencv_samples"
out="$work/spread"
for n in 3500 3800 4300; do
  [ -f "$out/graf_$n/summary.json" ] || "$bin" eval homography --image0 "$s/graf1.png" \
    --image1 "$s/graf3.png" --homography "$s/H1to3p.xml" --methods "$m" --max-keypoints "$n" \
    --out "$out/graf_$n" --threads "${THREADS:-1}" --quiet
  [ -f "$out/kitti_$n/summary.json" ] || "$bin" eval vo --layout kitti --images "$k/images" \
    --poses "$k/KITTI_00_gt.txt" --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 \
    --methods "$m" --max-keypoints "$n" --out "$out/kitti_$n" --threads "${THREADS:-1}" --quiet
done
for n in 3500 3800 4300; do
  echo "== $n keypoints"
  grep -E '^\| (shipped|s18) ' "$out/graf_$n/summary.md" | cut -d'|' -f2,3 | sed 's/^/graf corner error: /'
  grep -E '^\| (shipped|s18) ' "$out/kitti_$n/summary.md" | cut -d'|' -f2,3,4,7 | sed 's/^/KITTI ate | mte | aktl: /'
done
