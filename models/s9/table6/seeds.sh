#!/bin/bash
# Mean ± std over seeds from the batch evaluations (eval_batch.sh) of Table 6.
set -euo pipefail
bin=/work/s9/traqpoint_bin3; e=/work/s8/t6/eval_b
b=$(ls -d $e/*/ | xargs -n1 basename)
args() { for x in $b; do [ -f "$e/$x/$1/summary.json" ] && echo "$e/$x/$1/summary.json"; done; }
"$bin" eval seeds $(args ablation) --metrics aktl,ate,mte,auc@5,auc@10,auc@20,repeatability,localization_error_px,match_precision --out $e/../eval_seeds/heldout --quiet
"$bin" eval seeds $(args kitti_vo) --metrics aktl,ate,mte --out $e/../eval_seeds/kitti --quiet
"$bin" eval seeds $(args scannet) --metrics auc@5,auc@10,auc@20 --out $e/../eval_seeds/scannet --quiet
