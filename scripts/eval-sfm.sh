#!/usr/bin/env bash
# SfM statistics through the real COLMAP for trained variants beside SIFT and ORB, on a
# held-out generated scene (640x480, seed 2000) and, when given, on the KITTI frames.
#
#   scripts/eval-sfm.sh WORK_DIR [SHARED_DATA_DIR]
#
# WORK_DIR is the one of scripts/ablation.sh (runs/<name>/model.tqp must exist).
# Environment: TRAQPOINT_BIN, SFM_VARIANTS (run folder names under WORK_DIR/runs; default
# "full_s0 no_rl_s0 pairwise_s0", the names scripts/ablation.sh gives), SFM_THREADS
# (default 0 = all cores; the README's KITTI table used 1), SFM_DATASETS (default "generated
# kitti"; kitti needs SHARED_DATA_DIR).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(cd "$1" && pwd)"
shared="${2:-}"
bin="${TRAQPOINT_BIN:-$root/build/bin/traqpoint}"
threads="${SFM_THREADS:-0}"
datasets="${SFM_DATASETS:-generated kitti}"
methods="sift,orb"
for v in ${SFM_VARIANTS:-full_s0 no_rl_s0 pairwise_s0}; do methods="$methods,$v=$work/runs/$v/model.tqp"; done

if [[ " $datasets " == *" generated "* ]]; then
  [ -f "$work/scenes/sfm/manifest.json" ] ||
    "$bin" make-scenes --out "$work/scenes/sfm" --scenes 1 --frames 16 --seed 2000 \
      --width 640 --height 480 --trajectories orbit --quiet
  # The generated frames carry few SIFT-scale corners (mip-mapped textures), so the initial
  # pair needs fewer inliers than colmap's default 100.
  "$bin" eval sfm --images "$work/scenes/sfm/scene_0000/images" --methods "$methods" \
    --max-keypoints 4096 --score-threshold 0 --init-min-inliers 30 \
    --threads "$threads" --out "$work/eval/sfm_generated" --quiet
fi
if [ -n "$shared" ] && [[ " $datasets " == *" kitti "* ]]; then
  "$bin" eval sfm --images "$shared/kitti_00_100-119/images" --methods "$methods" \
    --max-keypoints 4096 --score-threshold 0 --threads "$threads" --out "$work/eval/sfm_kitti" --quiet
fi
echo "done: $work/eval/sfm_*"
