#!/bin/bash
# Session 10: the single-seed Table 6 variants, same recipe/binary as the 3-seed table.
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
export TRAQPOINT_BIN=/work/s9/traqpoint_bin3 S1_MODEL=/work/main/models/traqpoint-s.tqp \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="no_rank no_dist seq3 seq7 n128 n512" SEEDS="0"
cd /work/main && bash scripts/ablation.sh /work/s8/t6 /work/shared/data
