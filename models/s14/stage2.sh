#!/bin/bash
# Session 14: stage 2 on the session-14 descriptor (the long stage-1 run, models/s13), seed 0,
# and the entropy weight chosen on VALIDATION scenes (seed 500), never on the evaluation sets.
# Trains no_rl, full (the Table-6 recipe), ent4 / ent16 (full with the entropy weight x4 / x16)
# and no_rank from one shared 120-step FAST prefix, then compares them on the validation scenes.
#   WORK=/work/s14/t6 models/s14/stage2.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s14/t6}"
bin="${BIN:-$root/build/bin/traqpoint}"
variants="${VARIANTS:-no_rl full ent4 ent16 no_rank}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
TRAQPOINT_BIN="$bin" S1_MODEL="$root/models/traqpoint-s.tqp" \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="$variants" SEEDS=0 TRAIN_ONLY=1 bash "$root/scripts/ablation.sh" "$work"
[ -f "$work/scenes/val/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val" --scenes 4 --frames 20 --seed 500 \
    --width 320 --height 240 --trajectories orbit forward pan --quiet
runs=()
for v in $variants; do runs+=("$work/runs/${v}_s0"); done
"$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/val" --out "$work/val_eval" --quiet
cat "$work/val_eval/summary.md"
