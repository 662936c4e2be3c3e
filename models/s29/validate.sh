#!/bin/bash
# Session 29, section 3 of README.md: n128 seeds as shipping candidates, on validation only.
# Each candidate gets the shipped file's edge test (`set-detector --edge-ratio 10 --edge-step
# 3`), then scripts/validate-stage1.sh (generated pairs, slambook2, the rig, aloe, the demo)
# and `eval vo` on the smooth 80-frame val640 scenes (models/s27/slow_scenes.sh's
# val640_smooth80: seed 500, 4 scenes, --smooth-paths) at the default NMS radius and at 14,
# with the shipped file, SIFT and ORB in the same commands.
#   WORK=/work/s29/val RUNS=/work/s29/t6/runs SHARED=../shared/data models/s29/validate.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
work="${WORK:?WORK}" runs="${RUNS:?RUNS: folder with n128_s1, n128_s2}" shared="${SHARED:?SHARED}"
threads="${THREADS:-2}"
mkdir -p "$work/cand"
specs=("shipped=$root/models/traqpoint-s.tqp")
for s in ${SEEDS:-1 2}; do
  c="$work/cand/n128_s$s.tqp"
  [ -f "$c" ] || "$bin" set-detector "$runs/n128_s$s/model.tqp" --edge-ratio 10 --edge-step 3 -o "$c" --quiet
  specs+=("n128_s$s=$c")
done
THREADS="$threads" TRAQPOINT_BIN="$bin" bash "$root/scripts/validate-stage1.sh" "$work" "$shared" "${specs[@]}"
smooth="$work/smooth80/val640_smooth80"
[ -f "$smooth/manifest.json" ] ||
  "$bin" make-scenes --out "$smooth" --scenes 4 --frames 80 --seed 500 --width 640 \
    --height 480 --trajectories orbit forward pan --smooth-paths --quiet --threads "$threads"
methods="$(IFS=,; echo "${specs[*]}"),sift,orb"
for r in 2 14; do
  for scene in "$smooth"/scene_*; do
    d="$work/smooth80/r${r}_$(basename "$scene")"
    [ -f "$d/summary.json" ] ||
      "$bin" eval vo --layout frames --frames "$scene" --methods "$methods" --nms-radius "$r" \
        --out "$d" --threads "$threads" --quiet > /dev/null
  done
done
/usr/bin/python3 - "$work/smooth80" <<'PY' | tee "$work/smooth80/summary.md"
import glob, json, sys
out = sys.argv[1]
print("| NMS radius | method | AKTL | ATE (m) | keypoints |\n|---:|---|---:|---:|---:|")
for r in (2, 14):
    acc = {}
    for f in sorted(glob.glob(f"{out}/r{r}_scene_*/summary.json")):
        for m, row in json.load(open(f)).items():
            if isinstance(row, dict) and "aktl" in row:
                acc.setdefault(m, []).append((row["aktl"], row["ate"], row["num_keypoints"]))
    for m, v in acc.items():
        n = len(v)
        print(f"| {r} | {m} | {sum(x[0] for x in v) / n:.2f} | {sum(x[1] for x in v) / n:.2f} | "
              f"{sum(x[2] for x in v) / n:.0f} |")
PY
