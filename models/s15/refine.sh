#!/bin/bash
# Session 15: match refinement of the shipped model (`--refine-radius R`: each matched keypoint
# of the second image moves to the most similar descriptor within R px; docs/features.md).
# The radius is chosen on VALIDATION data only:
#   - scripts/validate-stage1.sh with EVAL_FLAGS="--refine-radius R" (generated validation
#     scenes, the slambook2 RGB-D pairs, aloe stereo, the demo) into WORK/rR;
#   - `eval vo` on the 4 generated validation scenes (seed 500, 640x480) into WORK/rR/vo.
#   WORK=/work/s15/refine SHARED=../shared/data RADII="0 2 3 4" models/s15/refine.sh
# With EVAL=R (the chosen radius) it then runs the evaluation sets once, R against 0, SIFT and
# ORB in the same commands: KITTI 00 100-119 `eval vo`, graf1 -> graf3, the ScanNet sample.
# The validation scenes: WORK/scenes/val640 (made here if missing, as validate-stage1.sh does).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:-/work/s15/refine}" && cd "${WORK:-/work/s15/refine}" && pwd)"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
t="${THREADS:-1}"
model="$root/models/traqpoint-s.tqp"
done_() { [ -f "$1/summary.json" ]; }
[ -f "$work/scenes/val640/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val640" --scenes 4 --frames 20 --seed 500 \
    --width 640 --height 480 --trajectories orbit forward pan --quiet
for r in ${RADII:-0 2 3 4}; do
  mkdir -p "$work/r$r/scenes"
  [ -e "$work/r$r/scenes/val640" ] || ln -s "$work/scenes/val640" "$work/r$r/scenes/val640"
  EVAL_FLAGS="--refine-radius $r" THREADS="$t" TRAQPOINT_BIN="$bin" \
    bash "$root/scripts/validate-stage1.sh" "$work/r$r" "$shared" "shipped=$model" > "$work/r$r.log" 2>&1
  for s in "$work"/scenes/val640/scene_*; do
    o="$work/r$r/vo/$(basename "$s")"
    done_ "$o" || "$bin" eval vo --layout frames --frames "$s" --methods "shipped=$model,sift,orb" \
      --score-threshold 0 --refine-radius "$r" --out "$o" --threads "$t" --quiet
  done
  # Mean over the scenes of each method's VO metrics -> WORK/rR/vo_mean.md.
  /usr/bin/python3 - "$work/r$r" <<'PY'
import glob, json, sys
rows = {}
for f in sorted(glob.glob(sys.argv[1] + "/vo/scene_*/summary.json")):
    for m, v in json.load(open(f)).items():
        rows.setdefault(m, []).append(v)
keys = ["aktl", "ate", "mte", "rot_err", "num_matches"]
out = ["| method | scenes | " + " | ".join(keys) + " |", "|---|---:|" + "---:|" * len(keys)]
for m, vs in sorted(rows.items()):
    mean = [sum(v[k] for v in vs) / len(vs) for k in keys]
    out.append(f"| {m} | {len(vs)} | " + " | ".join(f"{x:.3f}" for x in mean) + " |")
open(sys.argv[1] + "/vo_mean.md", "w").write("\n".join(out) + "\n")
print("\n".join(out))
PY
done
[ -n "${EVAL:-}" ] || exit 0
k="$shared/kitti_00_100-119"
s="$shared/opencv_samples"
out="$work/eval_sets"
mkdir -p "$out"
for r in 0 "$EVAL"; do
  m="shipped=$model,sift,orb"
  done_ "$out/kitti_r$r" || "$bin" eval vo --layout kitti --images "$k/images" \
    --poses "$k/KITTI_00_gt.txt" --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 \
    --methods "$m" --refine-radius "$r" --out "$out/kitti_r$r" --threads "$t" --quiet
  done_ "$out/graf_r$r" || "$bin" eval homography --image0 "$s/graf1.png" --image1 "$s/graf3.png" \
    --homography "$s/H1to3p.xml" --methods "$m" --refine-radius "$r" --out "$out/graf_r$r" \
    --threads "$t" --quiet
  done_ "$out/scannet_r$r" || "$bin" eval pose \
    --pairs "$shared/scannet_sample/scannet_sample_pairs_with_gt.txt" \
    --images "$shared/scannet_sample/scannet_sample_images" --dataset scannet --methods "$m" \
    --refine-radius "$r" --out "$out/scannet_r$r" --threads "$t" --quiet
done
for f in "$out"/*/summary.md; do echo "== $f"; grep -v '^|--' "$f"; done
