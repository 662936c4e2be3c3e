#!/bin/bash
# Session 15: the rank reward at the scale of the detection rule (a 5 px rank patch, the NMS
# window, instead of the reference's 60 px at 480 px) with the entropy weight x4, seed 0, from
# the seed-0 FAST prefix of models/s14/stage2.sh; compared with ent4_s0 and no_rl_s0 on the
# VALIDATION scenes (seed 500) only.
#   S14=/work/s14/t6 WORK=/work/s15/t6 models/s15/rank_patch.sh   (after models/s15/table6.sh,
#   which links the session-14 scenes, prefixes and runs into WORK)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s15/t6}"
bin="${BIN:-$root/build/bin/traqpoint}"
variants="${VARIANTS:-rp5+ent4}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
TRAQPOINT_BIN="$bin" S1_MODEL="$root/models/traqpoint-s.tqp" PARALLEL=1 \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="$variants" SEEDS=0 TRAIN_ONLY=1 bash "$root/scripts/ablation.sh" "$work"
runs=("$work/runs/no_rl_s0" "$work/runs/ent4_s0")
for v in $variants; do runs+=("$work/runs/${v}_s0"); done
"$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/val" --out "$work/val_eval" --quiet
cat "$work/val_eval/summary.md"
