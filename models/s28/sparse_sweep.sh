#!/bin/bash
# Session 28 (issue 15): the NMS radius and keypoint budget for tracking, chosen on the smooth
# 80-frame validation scenes (models/s27/slow_scenes.sh's val640_smooth80: seed 500, 4 scenes,
# --smooth-paths). `eval vo` per scene with SIFT in the same command, mean of the 4 scenes.
# Validation only: KITTI is not run here. From the repo root:
#   SCENES=WORK/smooth80/scenes/val640_smooth80 OUT=WORK/sweep models/s28/sparse_sweep.sh
set -euo pipefail
bin=${BIN:-build/bin/traqpoint} sc=${SCENES:?SCENES: val640_smooth80} out=${OUT:?OUT}
model=${MODEL:-models/traqpoint-s.tqp}
configs=${CONFIGS:-"r3k4096 r4k4096 r5k4096 r6k4096 r4k2048 r5k2048 r6k2048 r8k2048 r6k1536"}
mkdir -p "$out"
for cfg in $configs; do
  r=${cfg#r}; r=${r%%k*}; k=${cfg#*k}
  for scene in "$sc"/scene_*; do
    d=$out/${cfg}_$(basename "$scene")
    [ -f "$d/summary.json" ] ||
      "$bin" eval vo --layout frames --frames "$scene" --methods "shipped=$model,sift" \
        --nms-radius "$r" --max-keypoints "$k" --out "$d" --threads 1 --quiet > /dev/null
  done
done
/usr/bin/python3 - "$out" $configs <<'PY' | tee "$out/summary.md"
import glob, json, sys
out, configs = sys.argv[1], sys.argv[2:]
print("| NMS radius | max keypoints | keypoints | AKTL | ATE (m) | SIFT AKTL | SIFT ATE (m) | AKTL / SIFT |")
print("|---:|---:|---:|---:|---:|---:|---:|---:|")
for c in configs:
    rows = [json.load(open(f)) for f in sorted(glob.glob(f"{out}/{c}_scene_*/summary.json"))]
    if not rows:
        continue
    m = lambda who, k: sum(r[who][k] for r in rows) / len(rows)
    r, k = c[1:].split("k")
    print(f"| {r} | {k} | {m('shipped','num_keypoints'):.0f} | {m('shipped','aktl'):.2f} | "
          f"{m('shipped','ate'):.2f} | {m('sift','aktl'):.2f} | {m('sift','ate'):.2f} | "
          f"{m('shipped','aktl') / m('sift','aktl'):.2f}x |")
PY
