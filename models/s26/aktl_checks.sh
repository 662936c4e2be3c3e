#!/bin/bash
# Session 26: why AKTL ties between Table 6's variants, on validation only (val640, make-scenes
# seed 500). 1) `eval ablation` at --max-keypoints 1024 (val/aktl_k1024.md); 2) `eval vo` on
# each val640 scene with the tracker's gate at 30 and 80 px, AKTL averaged over the 4 scenes.
#   RUNS=/work/s26/t6/runs VAL640=/work/s21/nms/scenes/val640 OUT=/work/s26/aktl models/s26/aktl_checks.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
runs="${RUNS:?RUNS: the table6.sh runs folder}" val="${VAL640:?VAL640: the val640 scenes}"
out="${OUT:?OUT: output folder}"
mkdir -p "$out"
"$bin" eval ablation --runs "$runs/full_s0" "$runs/no_rl_s0" --scenes "$val" --baselines sift \
  --max-keypoints 1024 --pairs-per-scene 1 --out "$out/k1024" --threads 1 --quiet
methods="full_s0=$runs/full_s0/model.tqp,no_rl_s0=$runs/no_rl_s0/model.tqp,sift"
for radius in 30 80; do
  for scene in "$val"/scene_*; do
    "$bin" eval vo --layout frames --frames "$scene" --methods "$methods" --track-radius "$radius" \
      --out "$out/r${radius}_$(basename "$scene")" --threads 1 --quiet > /dev/null
  done
  python3 - "$out" "$radius" <<'PY'
import glob, json, sys
out, radius = sys.argv[1], sys.argv[2]
acc = {}
for f in sorted(glob.glob(f"{out}/r{radius}_scene_*/summary.json")):
    for method, row in json.load(open(f)).items():
        if isinstance(row, dict) and "aktl" in row:
            acc.setdefault(method, []).append(row["aktl"])
print(f"track radius {radius} px, mean AKTL over {len(next(iter(acc.values())))} scenes:",
      ", ".join(f"{m} {sum(v) / len(v):.2f}" for m, v in acc.items()))
PY
done
