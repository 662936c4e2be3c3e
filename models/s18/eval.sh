#!/bin/bash
# Session 18: the evaluation sets, run once after the choice on validation data, for the new
# shipped file (models/traqpoint-s.tqp: models/s17's stage-1 continuation, 6000 more steps of
# the descriptor, with session 16's FAST-supervised detector unchanged) against the session-16
# file (git show 7343869:models/traqpoint-s.tqp), SIFT and ORB in the same commands: KITTI 00
# frames 100-119 (`eval vo`, `eval sfm`), graf1 -> graf3, the ScanNet sample, the demo.
#   WORK=/work/s18 SHARED=../shared/data models/s18/eval.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s18}"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
t="${THREADS:-2}"
out="$work/eval_sets"
mkdir -p "$out"
old="$work/s16_shipped.tqp"
[ -f "$old" ] || git -C "$root" show 7343869:models/traqpoint-s.tqp > "$old"
new="$root/models/traqpoint-s.tqp"
m="shipped=$new,s16=$old,sift,orb"
k="$shared/kitti_00_100-119"
s="$shared/opencv_samples"
done_() { [ -f "$1/summary.json" ]; }
done_ "$out/kitti" || "$bin" eval vo --layout kitti --images "$k/images" --poses "$k/KITTI_00_gt.txt" \
  --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 --methods "$m" --out "$out/kitti" \
  --threads "$t" --quiet > /dev/null
done_ "$out/graf" || "$bin" eval homography --image0 "$s/graf1.png" --image1 "$s/graf3.png" \
  --homography "$s/H1to3p.xml" --methods "$m" --out "$out/graf" --threads "$t" --quiet
done_ "$out/graf_r2" || "$bin" eval homography --image0 "$s/graf1.png" --image1 "$s/graf3.png" \
  --homography "$s/H1to3p.xml" --methods "$m" --refine-radius 2 --out "$out/graf_r2" \
  --threads "$t" --quiet
done_ "$out/scannet" || "$bin" eval pose --pairs "$shared/scannet_sample/scannet_sample_pairs_with_gt.txt" \
  --images "$shared/scannet_sample/scannet_sample_images" --dataset scannet --methods "$m" \
  --out "$out/scannet" --threads "$t" --quiet
for name in shipped s16; do
  model="$new"; [ "$name" = s16 ] && model="$old"
  done_ "$out/demo_$name" || "$bin" demo --model "$model" --out "$out/demo_$name" --threads "$t" --quiet
done
done_ "$out/sfm_kitti" || "$bin" eval sfm --images "$k/images" --methods "shipped=$new,s16=$old,sift" \
  --max-keypoints 4096 --score-threshold 0 --threads "$t" --out "$out/sfm_kitti" --quiet
for f in kitti graf graf_r2 scannet sfm_kitti; do echo "== $f"; grep -v '^|--' "$out/$f/summary.md"; done
for name in shipped s16; do echo "== demo $name"; cat "$out/demo_$name/summary.txt"; done
