#!/bin/bash
# Session 28: SfM through COLMAP at the tracking NMS radius, on validation only (the 20-frame
# smooth val640 scenes of models/s27/slow_scenes.sh; known intrinsics). The shipped file at
# R = 2 and R = 14 with SIFT in each command.
#   SCENES=WORK/smooth/scenes/val640_smooth OUT=WORK/sfm_val models/s28/sfm_val.sh
set -euo pipefail
bin=${BIN:-build/bin/traqpoint} sc=${SCENES:?SCENES} out=${OUT:?OUT}
for scene in "$sc"/scene_000[01]; do
  k=$(/usr/bin/python3 -c "import json,sys; K=json.load(open(sys.argv[1]))['frames'][0]['K']; print(K[0][0], K[1][1], K[0][2], K[1][2])" "$scene/frames.json")
  read -r fx fy cx cy <<< "$k"
  for r in ${RADII:-2 14}; do
    d=$out/r${r}_$(basename "$scene")
    [ -f "$d/summary.json" ] ||
      "$bin" eval sfm --images "$scene/images" --methods "shipped=${MODEL:-models/traqpoint-s.tqp},sift" \
        --nms-radius "$r" --fx "$fx" --fy "$fy" --cx "$cx" --cy "$cy" --out "$d" --threads 1 --quiet > /dev/null
    echo "== $(basename "$scene") R = $r"; grep -v '^|--' "$d/summary.md"
  done
done
