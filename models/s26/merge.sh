#!/bin/bash
# Session 26: the Table 6 evaluation ran in batches while later runs trained (eval_a: full and
# no_rl x 3 with SIFT and ORB; eval_b: pairwise_s0, _s1; eval_c: pairwise_s2; eval_d: match_s0;
# each /work/s26/eval-table6.sh, a copy of scripts/eval-table6.sh, at 1 thread). Every run's
# figures depend on that run alone, so the merged tables are models/s26/table6.sh's single
# batch. This merges them into WORK/eval/seeds_{heldout,kitti,scannet}.
#   WORK=/work/s26/t6 models/s26/merge.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: the table6.sh folder}"
bin="${BIN:-$root/build/bin/traqpoint}"
batches=()
for b in "$work"/eval_*; do [ -d "$b" ] && batches+=("$b"); done
compare=(--compare full:no_rl --compare full:pairwise)
# full:match once a batch has a match run
grep -qs '"match_s[0-9]*"' "$work"/eval_*/ablation/summary.json && compare+=(--compare full:match)
merge() {  # merge SET METRICS
  local set="$1" metrics="$2" files=()
  for b in "${batches[@]}"; do [ -f "$b/$set/summary.json" ] && files+=("$b/$set/summary.json"); done
  "$bin" eval seeds "${files[@]}" --metrics "$metrics" "${compare[@]}" --out "$work/eval/seeds_$3" --quiet
}
merge ablation aktl,ate,mte,auc@5,auc@10,auc@20,repeatability,localization_error_px,match_precision heldout
merge kitti_vo aktl,ate,mte kitti
merge scannet auc@5,auc@10,auc@20 scannet
echo "done: $work/eval/seeds_*/summary.md"
