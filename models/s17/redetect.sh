#!/bin/bash
# Session 17: the re-detection rank term (`train-policy --redetect-radius 3`, ours, not the
# paper's) against the reference's patch rank, on VALIDATION scenes only. `ent4+rd6` is
# session 14's RL recipe `ent4` (models/s14/stage2.sh: set-loo x4, entropy x4, frozen BN,
# 600 steps x 16 sequences) with the rank score replaced by re-detection within 6 px among
# the target map's 256 strongest NMS maxima (`ent4+rd3`, 3 px, was stopped at step 340: its
# rank part stayed at the random-point level; models/s17/README.md). It continues from the same 120-step FAST prefix
# (seed 0) as session 14's `ent4` and `no_rl`, which are evaluated beside it with SIFT/ORB.
#   WORK=/work/s14/t6 models/s17/redetect.sh
# WORK is models/s14/stage2.sh's folder (its scenes, descriptor cache, prefix and runs; that
# script re-creates them on a new machine with VARIANTS="no_rl ent4").
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s14/t6}"
bin="${BIN:-$root/build/bin/traqpoint}"
variants="${VARIANTS:-ent4+rd6}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
TRAQPOINT_BIN="$bin" S1_MODEL="$root/models/traqpoint-s.tqp" \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="$variants" SEEDS=0 PARALLEL="${PARALLEL:-1}" TRAIN_ONLY=1 \
  bash "$root/scripts/ablation.sh" "$work"
[ -f "$work/scenes/val/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val" --scenes 4 --frames 20 --seed 500 \
    --width 320 --height 240 --trajectories orbit forward pan --quiet
runs=()
for v in $variants ent4 no_rl; do runs+=("$work/runs/${v}_s0"); done
out="$work/val_redetect"
[ -f "$out/summary.json" ] ||
  "$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/val" --out "$out" --quiet
cat "$out/summary.md"
