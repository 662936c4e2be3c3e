#!/usr/bin/env bash
# The EVALUATION sets (issue 15: report, never tune), run once after a choice made on
# validation data: KITTI 00 frames 100-119 (`eval vo`, `eval sfm` through COLMAP), graf1 ->
# graf3 (`eval homography`, without and with --refine-radius 2), the ScanNet sample (`eval
# pose`) and the demo, for the given models with SIFT and ORB in the same commands. KITTI's
# `eval vo` runs twice: at the default NMS radius and at the tracking radius of session 28
# (`--nms-radius 14`, chosen on validation scenes; it changes TraqPoint's keypoints only).
#
#   scripts/eval-sets.sh OUT SHARED_DATA NAME=MODEL [NAME=MODEL ...]
#   e.g. scripts/eval-sets.sh /work/s18/eval_sets ../shared/data shipped=models/traqpoint-s.tqp \
#          s16=/work/s18/s16_shipped.tqp
#
# OUT receives kitti/, kitti_r14/, graf/, graf_r2/, scannet/, demo_NAME/ and sfm_kitti/ (SIFT only as the
# SfM baseline); a step whose summary.json exists is not run again. Environment:
# TRAQPOINT_BIN, THREADS (2), EVAL_FLAGS (extra flags of every command but `eval sfm`, e.g.
# "--flow-window 11": options of the matcher rather than the model), SKIP_SFM (non-empty: no
# `eval sfm`, which takes no such flags). Since session 20, `eval sfm` runs COLMAP on one thread
# (--colmap-threads 1, its default), so the SfM figures are the same every run (about 3 min a
# method).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="$(mkdir -p "$1" && cd "$1" && pwd)"
shared="$(cd "$2" && pwd)"
shift 2
bin="${TRAQPOINT_BIN:-$root/build/bin/traqpoint}"
t="${THREADS:-2}"
read -r -a extra <<< "${EVAL_FLAGS:-}"
models=""
for spec in "$@"; do models="$models${models:+,}$spec"; done
m="$models,sift,orb"
k="$shared/kitti_00_100-119"
s="$shared/opencv_samples"
done_() { [ -f "$1/summary.json" ]; }
done_ "$out/kitti" || "$bin" eval vo --layout kitti --images "$k/images" --poses "$k/KITTI_00_gt.txt" \
  --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 --methods "$m" --out "$out/kitti" \
  --threads "$t" --quiet "${extra[@]}" > /dev/null
done_ "$out/kitti_r14" || "$bin" eval vo --layout kitti --images "$k/images" --poses "$k/KITTI_00_gt.txt" \
  --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 --methods "$m" --nms-radius 14 \
  --out "$out/kitti_r14" --threads "$t" --quiet "${extra[@]}" > /dev/null
done_ "$out/graf" || "$bin" eval homography --image0 "$s/graf1.png" --image1 "$s/graf3.png" \
  --homography "$s/H1to3p.xml" --methods "$m" --out "$out/graf" --threads "$t" --quiet "${extra[@]}"
done_ "$out/graf_r2" || "$bin" eval homography --image0 "$s/graf1.png" --image1 "$s/graf3.png" \
  --homography "$s/H1to3p.xml" --methods "$m" --refine-radius 2 --out "$out/graf_r2" \
  --threads "$t" --quiet "${extra[@]}"
done_ "$out/scannet" || "$bin" eval pose --pairs "$shared/scannet_sample/scannet_sample_pairs_with_gt.txt" \
  --images "$shared/scannet_sample/scannet_sample_images" --dataset scannet --methods "$m" \
  --out "$out/scannet" --threads "$t" --quiet "${extra[@]}"
for spec in "$@"; do
  done_ "$out/demo_${spec%%=*}" ||
    "$bin" demo --model "${spec#*=}" --out "$out/demo_${spec%%=*}" --threads "$t" --quiet "${extra[@]}"
done
[ -n "${SKIP_SFM:-}" ] || done_ "$out/sfm_kitti" || "$bin" eval sfm --images "$k/images" --methods "$models,sift" \
  --max-keypoints 4096 --score-threshold 0 --threads "$t" --out "$out/sfm_kitti" --quiet
for f in kitti kitti_r14 graf graf_r2 scannet sfm_kitti; do
  [ -f "$out/$f/summary.md" ] || continue
  echo "== $f"; grep -v '^|--' "$out/$f/summary.md"
done
for spec in "$@"; do echo "== demo ${spec%%=*}"; cat "$out/demo_${spec%%=*}/summary.txt"; done
