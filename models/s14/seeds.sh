#!/bin/bash
# Session 14: `ent4` (the Table-6 `full` recipe with the entropy weight x4, chosen on the
# validation scenes by stage2.sh) against `no_rl`, 3 seeds each, on the session-14 descriptor.
# Seed 0 comes from stage2.sh (same WORK); this trains seeds 1 and 2 and evaluates all six runs
# on the held-out scenes, KITTI and the ScanNet sample (mean ± std over seeds, SIFT and ORB).
#   WORK=/work/s14/t6 SHARED=../shared/data models/s14/seeds.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s14/t6}"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
TRAQPOINT_BIN="${BIN:-$root/build/bin/traqpoint}" S1_MODEL="$root/models/traqpoint-s.tqp" \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="no_rl ent4" SEEDS="0 1 2" bash "$root/scripts/ablation.sh" "$work" "$shared"
