#!/bin/bash
# Session 15: Table 6 on the session-14 descriptor with the entropy weight x4 in every RL
# variant (`ent4` is `full`): trains `pairwise+ent4` (2-frame sequences) and `match+ent4`
# (the match reward) with seeds 0-2 from each seed's shared FAST prefix, then evaluates them
# with the 3-seed `ent4` and `no_rl` runs of models/s14/seeds.sh (held-out scenes, KITTI,
# ScanNet sample; mean ± std over seeds, SIFT and ORB in the same run).
#   S14=/work/s14/t6 WORK=/work/s15/t6 SHARED=../shared/data models/s15/table6.sh
# S14 holds the session-14 scenes, prefixes and runs (models/s14/stage2.sh and seeds.sh
# re-create them); WORK gets links to them, the new runs and eval/.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
s14="$(cd "${S14:-/work/s14/t6}" && pwd)"
work="${WORK:-/work/s15/t6}"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
mkdir -p "$work/runs"
[ -e "$work/scenes" ] || ln -s "$s14/scenes" "$work/scenes"
[ -e "$work/desc_cache" ] || ln -s "$s14/desc_cache" "$work/desc_cache"
for r in pre_s0 pre_s1 pre_s2 ent4_s0 ent4_s1 ent4_s2 no_rl_s0 no_rl_s1 no_rl_s2; do
  [ -e "$work/runs/$r" ] || ln -s "$s14/runs/$r" "$work/runs/$r"
done
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
TRAQPOINT_BIN="${BIN:-$root/build/bin/traqpoint}" S1_MODEL="$root/models/traqpoint-s.tqp" \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4" \
  VARIANTS="ent4 no_rl pairwise+ent4 match+ent4" SEEDS="0 1 2" \
  bash "$root/scripts/ablation.sh" "$work" "$shared"
