#!/bin/bash
# Session 12: seeds 1 and 2 of no_rank (the single-seed row that did not collapse), same recipe.
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
export TRAQPOINT_BIN=/work/s9/traqpoint_bin3 S1_MODEL=/work/main/models/traqpoint-s.tqp \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="no_rank" SEEDS="1 2" PREFIX_ONLY=0
cd /work/main && bash scripts/ablation.sh /work/s8/t6 /work/shared/data
