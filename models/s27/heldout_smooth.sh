#!/bin/bash
# Session 27: Table 6's AKTL where the tracker can follow the camera. The
# held-out scenes of models/s26/table6.sh (seed 1000, 6 x 20 frames) move the true point beyond
# the tracker's 30 px gate in about half the steps (models/s27/slow_scenes.sh shows it on
# validation), so this renders the same 6 scenes and paths with 80 frames and
# --smooth-paths, runs `eval vo` per scene for every Table 6 run with SIFT and ORB (about
# 20 min at 2 threads), averages each method over the scenes and gives the means to
# `eval seeds --compare`.
#   OUT=/work/s27/heldout_smooth RUNS=/work/s26/t6/runs THREADS=2 models/s27/heldout_smooth.sh
# EVAL_FLAGS adds `eval vo` flags (session 28: EVAL_FLAGS="--nms-radius 14"); VARIANTS picks
# the rows (default: full no_rl pairwise match).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
out="${OUT:?OUT: output folder}" runs="${RUNS:?RUNS: the Table 6 runs folder}"
threads="${THREADS:-1}"
variants="${VARIANTS:-full no_rl pairwise match}"
mkdir -p "$out"
scenes="$out/scenes/heldout640_smooth"
[ -f "$scenes/manifest.json" ] ||
  "$bin" make-scenes --out "$scenes" --scenes 6 --frames 80 --seed 1000 --width 640 \
    --height 480 --trajectories orbit forward pan --smooth-paths --quiet --threads "$threads"
methods="sift,orb"
for v in $variants; do
  for r in "$runs/${v}"_s[0-9]; do
    [ -f "$r/model.tqp" ] && methods="$methods,$(basename "$r")=$r/model.tqp"
  done
done
for scene in "$scenes"/scene_*; do
  dir="$out/vo_$(basename "$scene")"
  [ -f "$dir/summary.json" ] ||
    "$bin" eval vo --layout frames --frames "$scene" --methods "$methods" --out "$dir" \
      --threads "$threads" ${EVAL_FLAGS:-} --quiet > /dev/null
done
/usr/bin/python3 - "$out" <<'PY'
import glob, json, sys
out = sys.argv[1]
acc = {}
for f in sorted(glob.glob(f"{out}/vo_scene_*/summary.json")):
    for m, row in json.load(open(f)).items():
        if isinstance(row, dict) and "aktl" in row:
            for k in ("aktl", "ate", "mte", "mean_track_len"):
                acc.setdefault(m, {}).setdefault(k, []).append(row[k])
mean = {m: {k: sum(v) / len(v) for k, v in d.items()} for m, d in acc.items()}
json.dump(mean, open(f"{out}/scene_means.json", "w"), indent=1)
PY
compare=()
if compgen -G "$runs/full_s[0-9]" > /dev/null; then  # full:<each other variant>, when full ran
  for v in $variants; do [ "$v" != full ] && compare+=(--compare "full:$v"); done
fi
"$bin" eval seeds "$out/scene_means.json" --metrics aktl,ate,mte,mean_track_len "${compare[@]}" \
  --out "$out/seeds" --quiet
cat "$out/seeds/summary.md"
