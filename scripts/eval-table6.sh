#!/usr/bin/env bash
# Evaluates Table 6 runs beside SIFT and ORB and reports the mean ± standard deviation over
# seeds (scripts/ablation.sh's steps 4-5, for run folders trained by any script):
#
#   scripts/eval-table6.sh OUT HELDOUT_SCENES [SHARED_DATA_DIR] -- RUN_DIR...
#
# Each RUN_DIR is a train-policy folder (model.tqp inside) named <variant>_s<seed>; a symbolic
# link with that name is fine, and `eval seeds` groups the rows by the name without _s<seed>.
# HELDOUT_SCENES: a make-scenes folder whose seed no training or choice used. SHARED_DATA_DIR
# (e.g. ../shared/data) adds KITTI 00 frames 100-119 (`eval vo`) and the ScanNet sample
# (`eval pose`). Tables: OUT/seeds_{heldout,kitti,scannet}/summary.md. Steps whose summary
# exists are skipped, so a rerun after a kill continues.
# Each seed table also compares groups (`eval seeds --compare`: difference of the means, pooled
# std, ratio), by default `full` against every other variant, the form of the stage-2 targets.
# Environment: TRAQPOINT_BIN (default build/bin/traqpoint), BASELINES (default sift,orb; empty
# for none, e.g. in a second batch of runs), THREADS (default: all cores),
# COMPARE (group pairs A:B, space-separated; default full:<each other variant> when a full_s*
# run is given).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="${TRAQPOINT_BIN:-$root/build/bin/traqpoint}"
base="${BASELINES-sift,orb}"
usage() { echo "usage: $0 OUT HELDOUT_SCENES [SHARED_DATA_DIR] -- RUN_DIR..." >&2; exit 2; }
[ $# -ge 4 ] || usage
out="$1" heldout="$2"; shift 2
shared=""
if [ "$1" != "--" ]; then shared="$1"; shift; fi
[ "${1:-}" = "--" ] || usage
shift
[ $# -ge 1 ] || usage
runs=() methods="$base"
for r in "$@"; do
  [ -f "$r/model.tqp" ] || { echo "error: $r/model.tqp: no trained model in this run folder" >&2; exit 1; }
  runs+=("$r")
  methods="${methods:+$methods,}$(basename "$r")=$r/model.tqp"
done
groups="$(for r in "$@"; do basename "$r" | sed 's/_s[0-9][0-9]*$//'; done | awk '!seen[$0]++')"
if [ -z "${COMPARE+x}" ]; then
  COMPARE=""
  if echo "$groups" | grep -qx full; then
    for g in $groups; do [ "$g" = full ] || COMPARE="$COMPARE full:$g"; done
  fi
fi
compare=()
for pair in $COMPARE; do compare+=(--compare "$pair"); done
[ -f "$heldout/manifest.json" ] || { echo "error: $heldout/manifest.json: not a make-scenes folder" >&2; exit 1; }
mkdir -p "$out"
step() {  # step NAME COMMAND...: runs COMMAND unless OUT/NAME/summary.json exists
  local name="$1"; shift
  [ -f "$out/$name/summary.json" ] && return 0
  "$@" ${THREADS:+--threads "$THREADS"}
}
step ablation "$bin" eval ablation --runs "${runs[@]}" --scenes "$heldout" --baselines "$base" \
  --out "$out/ablation" --quiet
step seeds_heldout "$bin" eval seeds "$out/ablation" \
  --metrics aktl,ate,mte,auc@5,auc@10,auc@20,repeatability,localization_error_px,match_precision \
  ${compare[@]+"${compare[@]}"} --out "$out/seeds_heldout" --quiet
if [ -n "$shared" ]; then
  kitti="$shared/kitti_00_100-119"
  step kitti_vo "$bin" eval vo --layout kitti --images "$kitti/images" --poses "$kitti/KITTI_00_gt.txt" \
    --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 --methods "$methods" \
    --score-threshold 0 --out "$out/kitti_vo" --quiet
  step seeds_kitti "$bin" eval seeds "$out/kitti_vo" --metrics aktl,ate,mte \
    ${compare[@]+"${compare[@]}"} --out "$out/seeds_kitti" --quiet
  scannet="$shared/scannet_sample"
  step scannet "$bin" eval pose --pairs "$scannet/scannet_sample_pairs_with_gt.txt" \
    --images "$scannet/scannet_sample_images" --dataset scannet --methods "$methods" \
    --out "$out/scannet" --quiet
  step seeds_scannet "$bin" eval seeds "$out/scannet" --metrics auc@5,auc@10,auc@20 \
    ${compare[@]+"${compare[@]}"} --out "$out/seeds_scannet" --quiet
fi
echo "done: $out/seeds_*/summary.md"
