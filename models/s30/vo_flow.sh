#!/bin/bash
# Session 30: does --flow-window help tracking? VALIDATION only: `eval vo` on the smooth
# 80-frame val640 scenes (models/s27/slow_scenes.sh's val640_smooth80: seed 500, 4 scenes,
# --smooth-paths) at the tracking radius (--nms-radius 14), without and with the refinement,
# the shipped file, SIFT and ORB in the same commands.
#   WORK=/work/s30/vo FLOW="11:2:4" models/s30/vo_flow.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:?WORK}" && cd "$WORK" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
threads="${THREADS:-2}"
IFS=: read -r w levels shift <<< "${FLOW:?FLOW: W:LEVELS:MAX_SHIFT}"
smooth="$work/scenes/val640_smooth80"
[ -f "$smooth/manifest.json" ] ||
  "$bin" make-scenes --out "$smooth" --scenes 4 --frames 80 --seed 500 --width 640 \
    --height 480 --trajectories orbit forward pan --smooth-paths --quiet --threads "$threads"
methods="shipped=$root/models/traqpoint-s.tqp,sift,orb"
for cfg in off "w${w}_l${levels}_s${shift}"; do
  flags=()
  [ "$cfg" = off ] || flags=(--flow-window "$w" --flow-levels "$levels" --flow-max-shift "$shift")
  for scene in "$smooth"/scene_*; do
    d="$work/$cfg/$(basename "$scene")"
    [ -f "$d/summary.json" ] ||
      "$bin" eval vo --layout frames --frames "$scene" --methods "$methods" --nms-radius 14 \
        "${flags[@]}" --out "$d" --threads "$threads" --quiet > /dev/null
  done
done
/usr/bin/python3 - "$work" <<'PY' | tee "$work/vo_flow.md"
import glob, json, os, sys
work = sys.argv[1]
print("| refinement | method | AKTL | ATE (m) | MTE (m) | rotation error (deg) |\n|---|---|---:|---:|---:|---:|")
for cfg in sorted(d for d in os.listdir(work) if d == "off" or d.startswith("w")):
    acc = {}
    for f in sorted(glob.glob(f"{work}/{cfg}/scene_*/summary.json")):
        for m, row in json.load(open(f)).items():
            if isinstance(row, dict) and "aktl" in row:
                acc.setdefault(m, []).append([row[k] for k in ("aktl", "ate", "mte", "rot_err")])
    for m, v in acc.items():
        mean = [sum(x[i] for x in v) / len(v) for i in range(4)]
        print(f"| {cfg} | {m} | {mean[0]:.2f} | {mean[1]:.2f} | {mean[2]:.2f} | {mean[3]:.2f} |")
PY
