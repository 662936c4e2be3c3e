#!/bin/bash
# Evaluates a batch of Table 6 runs exactly as scripts/ablation.sh steps 4-5 do, into
# $work/eval_b/<batch>; BASELINES (default sift,orb) are evaluated alongside. The batches are
# merged by `eval seeds` afterwards.
set -euo pipefail
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
batch="$1"; shift
bin=/work/s9/traqpoint_bin3; work=/work/s8/t6; shared=/work/shared/data
base="${BASELINES-sift,orb}"
out=$work/eval_b/$batch; mkdir -p $out
runs=(); methods="$base"
for n in "$@"; do runs+=("$work/runs/$n"); methods="${methods:+$methods,}$n=$work/runs/$n/model.tqp"; done
"$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/heldout" --baselines "$base" --out "$out/ablation" --quiet
kitti="$shared/kitti_00_100-119"
"$bin" eval vo --layout kitti --images "$kitti/images" --poses "$kitti/KITTI_00_gt.txt" \
  --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 --methods "$methods" \
  --score-threshold 0 --out "$out/kitti_vo" --quiet
scannet="$shared/scannet_sample"
"$bin" eval pose --pairs "$scannet/scannet_sample_pairs_with_gt.txt" \
  --images "$scannet/scannet_sample_images" --dataset scannet --methods "$methods" \
  --out "$out/scannet" --quiet
echo "batch $batch done"
