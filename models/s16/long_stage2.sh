#!/bin/bash
# Session 16: the untested axis of Table 6, a longer stage 2. `ent4` (= `full` with the
# entropy weight x4) and `no_rl` trained for 3000 steps x 16 sequences (5x the Table-6 budget)
# with seed 0, from their own shared 120-step FAST prefix, on the session-14 descriptor and
# scenes. Then the two long runs and the 600-step runs of session 14 (seed 0) are evaluated in
# the same commands with SIFT and ORB: first on validation data (the validation scenes at
# 320x240, the stage-1 validation sets at 640x480 with the shipped model), then, reported only,
# on the held-out scenes, KITTI 00 frames 100-119 and the ScanNet sample.
#   S14=/work/s14/t6 WORK=/work/s16/long SHARED=../shared/data VGA_SCENES=/work/s14/scenes/val640 \
#     models/s16/long_stage2.sh
# Every step resumes (rerun after a kill, but never while a run of it still trains).
# TRAIN_ONLY=1 stops after training.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
s14="$(cd "${S14:-/work/s14/t6}" && pwd)"
work="${WORK:-/work/s16/long}"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs" "$work/cmp"
[ -e "$work/scenes" ] || ln -s "$s14/scenes" "$work/scenes"
[ -e "$work/desc_cache" ] || ln -s "$s14/desc_cache" "$work/desc_cache"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
# The descriptor comes from the shipped file (--reset-detector keeps only that branch); it is
# the same in the session-14 file and in the file this script's no_rl run became.
TRAQPOINT_BIN="$bin" S1_MODEL="$root/models/traqpoint-s.tqp" S2_STEPS=3000 \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="ent4 no_rl" SEEDS="0" TRAIN_ONLY=1 \
  bash "$root/scripts/ablation.sh" "$work"
[ "${TRAIN_ONLY:-0}" = 1 ] && exit 0

# The comparison: 3000-step runs (suffix x5) beside the 600-step runs of session 14.
for v in ent4 no_rl; do
  [ -e "$work/cmp/${v}x5_s0" ] || ln -s "$work/runs/${v}_s0" "$work/cmp/${v}x5_s0"
  [ -e "$work/cmp/${v}_s0" ] || ln -s "$s14/runs/${v}_s0" "$work/cmp/${v}_s0"
done
names="ent4x5_s0 no_rlx5_s0 ent4_s0 no_rl_s0"
runs=(); methods="sift,orb"
for n in $names; do runs+=("$work/cmp/$n"); methods="$methods,$n=$work/cmp/$n/model.tqp"; done
ev="$work/eval"
# Validation (where a choice is made): the validation scenes at 320x240, then the stage-1
# validation sets at 640x480 against the shipped model (VGA_SCENES: an existing folder of the
# seed-500 640x480 validation scenes to link instead of generating it).
[ -f "$work/scenes/val/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val" --scenes 4 --frames 20 --seed 500 \
    --width 320 --height 240 --trajectories orbit forward pan --quiet
[ -f "$ev/val/summary.json" ] || "$bin" eval ablation --runs "${runs[@]}" \
  --scenes "$work/scenes/val" --out "$ev/val" --quiet
mkdir -p "$work/vga/scenes"
[ -e "$work/vga/scenes/val640" ] || [ -z "${VGA_SCENES:-}" ] ||
  ln -s "$(cd "$VGA_SCENES" && pwd)" "$work/vga/scenes/val640"
# "s14" is the file shipped before this script's no_rl run replaced it (same descriptor).
s14_file="$work/s14_shipped.tqp"
[ -f "$s14_file" ] || git -C "$root" show a6ba8b5:models/traqpoint-s.tqp > "$s14_file"
THREADS="${THREADS:-2}" bash "$root/scripts/validate-stage1.sh" "$work/vga" "$shared" \
  "s14=$s14_file" "no_rlx5=$work/cmp/no_rlx5_s0/model.tqp" \
  "ent4x5=$work/cmp/ent4x5_s0/model.tqp" > "$work/vga.log"
# Report only: held-out scenes, KITTI 00 frames 100-119, the ScanNet sample.
[ -f "$ev/heldout/summary.json" ] || "$bin" eval ablation --runs "${runs[@]}" \
  --scenes "$work/scenes/heldout" --out "$ev/heldout" --quiet
kitti="$shared/kitti_00_100-119"
[ -f "$ev/kitti_vo/summary.json" ] || "$bin" eval vo --layout kitti --images "$kitti/images" \
  --poses "$kitti/KITTI_00_gt.txt" --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 \
  --methods "$methods" --score-threshold 0 --out "$ev/kitti_vo" --quiet > /dev/null
scannet="$shared/scannet_sample"
[ -f "$ev/scannet/summary.json" ] || "$bin" eval pose \
  --pairs "$scannet/scannet_sample_pairs_with_gt.txt" --images "$scannet/scannet_sample_images" \
  --dataset scannet --methods "$methods" --out "$ev/scannet" --quiet
echo "done: $ev"
