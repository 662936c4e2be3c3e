#!/bin/bash
# Session 30: `eval sfm --flow-window` (PlaceKeypointsByFlow: each matched keypoint placed once,
# by Lucas-Kanade from its match in the latest earlier image) on VALIDATION only: the first two
# 20-frame smooth val640 scenes (models/s28/sfm_val.sh's protocol: make-scenes seed 500,
# --smooth-paths, known intrinsics, 1 thread), the shipped file and SIFT in each command,
# without and with the placement.
#   WORK=/work/s30/sfm FLOW=11:2:4 models/s30/sfm_flow.sh    (FLOW=11:2:4:1: --flow-normalize)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:?WORK}" && cd "$WORK" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
IFS=: read -r w levels shift norm <<< "${FLOW:?FLOW: W:LEVELS:MAX_SHIFT[:NORM]}"
sc="$work/scenes/val640_smooth"
[ -f "$sc/manifest.json" ] ||
  "$bin" make-scenes --out "$sc" --scenes 4 --frames 20 --seed 500 --width 640 --height 480 \
    --trajectories orbit forward pan --smooth-paths --quiet --threads 2
for scene in "$sc"/scene_000[01]; do
  k=$(/usr/bin/python3 -c "import json,sys; K=json.load(open(sys.argv[1]))['frames'][0]['K']; print(K[0][0], K[1][1], K[0][2], K[1][2])" "$scene/frames.json")
  read -r fx fy cx cy <<< "$k"
  suffix=""
  [ "${norm:-0}" = 0 ] || suffix="_n"
  for cfg in off "w${w}_l${levels}_s${shift}${suffix}"; do
    flags=()
    [ "$cfg" = off ] || flags=(--flow-window "$w" --flow-levels "$levels" --flow-max-shift "$shift")
    [ "$cfg" = off ] || [ -z "$suffix" ] || flags+=(--flow-normalize)
    d="$work/${cfg}_$(basename "$scene")"
    [ -f "$d/summary.json" ] ||
      "$bin" eval sfm --images "$scene/images" --methods "shipped=$root/models/traqpoint-s.tqp,sift" \
        "${flags[@]}" --fx "$fx" --fy "$fy" --cx "$cx" --cy "$cy" --out "$d" --threads 1 --quiet > /dev/null
    echo "== $(basename "$scene") $cfg"; grep -v '^|--' "$d/summary.md"
  done
done | tee "$work/sfm_flow.md"
