#!/usr/bin/env bash
# Compares stage-1 descriptors on the VALIDATION data only (issue 15: never KITTI, ScanNet or
# graf): generated validation scenes at 640x480 (seed 500), the slambook2 ch5 RGB-D frames of
# ../shared (poses from the data set), the opencv_samples chessboard stereo rig's 13 pairs
# (scripts/rig-pose-pairs.py), the opencv_samples aloe stereo pair with its disparity
# map (`eval stereo`, at 640 px) and the demo's two warped photo pairs. SIFT and ORB run in the
# same commands.
#
#   scripts/validate-stage1.sh WORK_DIR SHARED_DATA NAME=MODEL [NAME=MODEL ...]
#   e.g. scripts/validate-stage1.sh /work/s7 /work/shared/data shipped=models/traqpoint-s.tqp \
#          vga=/work/s7/runs/s1_vga/model.tqp
#
# WORK_DIR receives scenes/val640 (if missing), rig/ (the undistorted rig pairs) and
# val_eval/stage1/{scenes,slambook2,rig,aloe,demo_NAME};
# a step whose summary.json exists is not run again (delete the folder to redo it).
# Environment: TRAQPOINT_BIN, THREADS (2), EVAL_FLAGS (extra flags of every eval pose, eval
# stereo and demo call, e.g. "--refine-radius 2": options of the matcher rather than the model).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mkdir -p "$1" && cd "$1" && pwd)"
shared="$2"
shift 2
bin="${TRAQPOINT_BIN:-$root/build/bin/traqpoint}"
threads="${THREADS:-2}"
read -r -a extra <<< "${EVAL_FLAGS:-}"
out="$work/val_eval/stage1"
mkdir -p "$out"
bash "$root/scripts/check-photos.sh" "$bin"  # the validation scenes depend on the photo library

[ -f "$work/scenes/val640/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val640" --scenes 4 --frames 20 --seed 500 \
    --width 640 --height 480 --trajectories orbit forward pan --quiet

methods=""
for spec in "$@"; do methods="$methods${methods:+,}$spec"; done
methods="$methods,sift,orb"

[ -f "$out/scenes/summary.json" ] || "$bin" eval pose --layout scenes --images "$work/scenes/val640" --methods "$methods" \
  --out "$out/scenes" --threads "$threads" "${extra[@]}"

rgbd="$shared/slambook2_rgbd/ch5/rgbd"
/usr/bin/python3 "$root/scripts/rgbd-pose-pairs.py" "$rgbd" > "$out/slambook2_pairs.txt"
[ -f "$out/slambook2/summary.json" ] || "$bin" eval pose --pairs "$out/slambook2_pairs.txt" --images "$rgbd/color" --methods "$methods" \
  --out "$out/slambook2" --threads "$threads" "${extra[@]}"

samples="$shared/opencv_samples"
# The chessboard stereo rig: 13 real pairs, the rig pose calibrated again from the boards.
[ -f "$work/rig/pairs.txt" ] || /usr/bin/python3 "$root/scripts/rig-pose-pairs.py" "$samples" "$work/rig"
[ -f "$out/rig/summary.json" ] || "$bin" eval pose --pairs "$work/rig/pairs.txt" --images "$work/rig/images" --methods "$methods" \
  --out "$out/rig" --threads "$threads" "${extra[@]}"

[ -f "$out/aloe/summary.json" ] || "$bin" eval stereo --left "$samples/aloeL.jpg" --right "$samples/aloeR.jpg" \
  --disparity "$samples/aloeGT.png" --resize 640 --methods "$methods" --out "$out/aloe" --threads "$threads" "${extra[@]}"

for spec in "$@"; do
  name="${spec%%=*}"
  [ -f "$out/demo_$name/summary.json" ] || "$bin" demo --model "${spec#*=}" --out "$out/demo_$name" --threads "$threads" --quiet "${extra[@]}"
  echo "demo $name:"
  cat "$out/demo_$name/summary.txt"
done
