#!/bin/bash
# Session 22 (issue 15 item 1: "mix in homography pairs of real photos if that measurably
# helps"). Session 12 tried 30% warped pairs for 500 steps and saw no gain; session 21 found
# that 2000 more steps on generated scenes alone leave aloe unchanged (its `ctrl` arm). This
# arm is `ctrl`'s run with half of the pairs replaced by warped, relit crops of the real
# photographs (`--homography-fraction 0.5`; the demo's /usr/share/backgrounds held out):
#   hom50: the session-19 file (the shipped one), 2000 steps x 4 pairs at 640x480, AdamW 2e-4
#          cosine to 1e-5, seed 21, 2048 matches per pair, models/s13's 600 generated scenes.
# Everything but the fraction is models/s21/stage1_deep.sh's `ctrl`, so the two compare on
# the same schedule (the batches differ where a pair is replaced).
#   WORK=/work/s22/hom SCENES=/work/s21/cells/scenes/train_all nohup models/s22/stage1_hom.sh > hom.log 2>&1 &
# Rerun after a kill: it resumes from its checkpoint.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s22/hom}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
scenes="${SCENES:-$work/scenes/train_all}"
bash "$root/scripts/train-scenes.sh" "$scenes" "$bin"
shipped="$work/shipped.tqp"  # the session-19 file, shipped when this ran
[ -f "$shipped" ] || git -C "$root" show 84fcad3:models/traqpoint-s.tqp > "$shipped"
out="$work/runs/hom50"
[ -f "$out/model.tqp" ] && exit 0
resume=""
[ -f "$out/checkpoint.pt" ] && resume="--resume"
"$bin" train-descriptor --data "$scenes" --init "$shipped" --out "$out" --steps "${STEPS:-2000}" \
  --batch 4 --height 480 --width 640 --max-matches 2048 --lr 2e-4 --lr-min 1e-5 \
  --log-every 50 --ckpt-every 100 --seed 21 --threads "${THREADS:-1}" --workers 1 --quiet \
  --homography-fraction 0.5 $resume > "$out.log" 2>&1
