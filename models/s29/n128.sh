#!/bin/bash
# Session 29: Table 6's `n128` row (128 sampled points; models/s26/table6.sh's recipe) with
# seeds 1 and 2. Seed 0 (session 27) was the one row outside `full`'s seed spread: smooth
# held-out AKTL 7.82 at --nms-radius 14 against full's 7.16 ± 0.08 and no_rl's 7.17 ± 0.03.
# Training: models/s26/table6.sh (VARIANTS=n128 SEEDS="1 2", 2 runs side by side at 1 thread,
# about 1.6 h), from its start file (the session-24 shipped file, a7f4991) on models/s13's 600
# scenes. Evaluation, the same commands as seed 0's: scripts/eval-table6.sh on the held-out
# scenes (seed 1000, 6 x 20 frames), KITTI and ScanNet; models/s27/heldout_smooth.sh (the same
# 6 scenes, 80 frames, --smooth-paths) at the default NMS radius and at 14, SIFT and ORB in
# the same commands. Then models/s29/n128_table.py merges seed 0's committed figures
# (models/s26/eval, models/s28/eval) with the new ones into WORK/n128.md.
#   WORK=/work/s29/t6 SCENES=DIR/train_all SHARED=../shared/data nohup models/s29/n128.sh > n128.log 2>&1 &
# SCENES: scripts/train-scenes.sh DIR makes them (11 min) when missing. Resumes after a kill.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
bin="${BIN:-$root/build/bin/traqpoint}"
shared="${SHARED:?SHARED: ../shared/data}"
scenes="${SCENES:-$work/scenes/train_all}"
threads="${THREADS:-1}"
mkdir -p "$work"
bash "$root/scripts/train-scenes.sh" "$scenes" "$bin"
init="$work/init_s24.tqp"
[ -f "$init" ] || git -C "$root" show a7f4991:models/traqpoint-s.tqp > "$init"
WORK="$work" SCENES="$scenes" DESC_CACHE="$work/desc_cache" INIT="$init" BIN="$bin" \
  TRAIN_ONLY=1 PARALLEL=2 VARIANTS=n128 SEEDS="1 2" bash "$root/models/s26/table6.sh"
heldout="$work/scenes/heldout640"
[ -f "$heldout/manifest.json" ] ||
  "$bin" make-scenes --out "$heldout" --scenes 6 --frames 20 --seed 1000 --width 640 \
    --height 480 --trajectories orbit forward pan --quiet --threads "$threads"
runs=("$work/runs/n128_s1" "$work/runs/n128_s2")
TRAQPOINT_BIN="$bin" BASELINES="" COMPARE="" THREADS="$threads" \
  bash "$root/scripts/eval-table6.sh" "$work/eval" "$heldout" "$shared" -- "${runs[@]}"
OUT="$work/hs" RUNS="$work/runs" BIN="$bin" VARIANTS=n128 THREADS="$threads" \
  bash "$root/models/s27/heldout_smooth.sh"
mkdir -p "$work/hs_r14/scenes"
[ -e "$work/hs_r14/scenes/heldout640_smooth" ] ||
  ln -s "$work/hs/scenes/heldout640_smooth" "$work/hs_r14/scenes/heldout640_smooth"
OUT="$work/hs_r14" RUNS="$work/runs" BIN="$bin" VARIANTS=n128 THREADS="$threads" \
  EVAL_FLAGS="--nms-radius 14" bash "$root/models/s27/heldout_smooth.sh"
/usr/bin/python3 "$root/models/s29/n128_table.py" "$root" "$work" | tee "$work/n128.md"
