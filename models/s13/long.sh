#!/bin/bash
# Session 13: the issue-15 stage-1 run at VGA, spread over sessions (--resume).
#   WORK=/work/s13 BIN=build/bin/traqpoint THREADS=2 models/s13/long.sh
# 6000 steps x 4 pairs at 640x480 from the shipped model, AdamW 3e-4 cosine to 1e-5, seed 13,
# 2048 matches per pair, on 600 generated scenes x 12 frames (a/: seed 0, 200 scenes;
# b/: seed 1, 400 scenes; textures from `scripts/install-deps.sh --photos`).
# A fresh machine re-creates the scenes (about 7 min). The run finished in session 14 and its
# model is the shipped one; the committed run folder models/s13/s1_long/ keeps its config,
# metrics and curve (the checkpoint was dropped then). A rerun from scratch starts from the
# model the run started from, the session-7 shipped file, read from git history (9029fc3).
# To pause: `kill -INT` the trainer, or let --stop-at-step stop it at a checkpoint.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s13}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
bash "$root/scripts/check-photos.sh" "$bin"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
scenes="$work/scenes/train_all"
[ -f "$scenes/a/manifest.json" ] ||
  "$bin" make-scenes --out "$scenes/a" --scenes 200 --frames 12 --seed 0 --width 640 --height 480 --quiet
[ -f "$scenes/b/manifest.json" ] ||
  "$bin" make-scenes --out "$scenes/b" --scenes 400 --frames 12 --seed 1 --width 640 --height 480 --quiet
run="$work/runs/s1_long"
init="$work/s7_shipped.tqp"
[ -f "$init" ] || git -C "$root" show 9029fc3:models/traqpoint-s.tqp > "$init"
resume=""
[ -f "$run/checkpoint.pt" ] && resume="--resume"
exec "$bin" train-descriptor --data "$scenes" --init "$init" \
  --out "$run" --steps 6000 --batch 4 --height 480 --width 640 --max-matches 2048 \
  --lr 3e-4 --lr-min 1e-5 --log-every 50 --ckpt-every 100 --seed 13 --threads "${THREADS:-2}" \
  --workers 1 --quiet ${STOP_AT:+--stop-at-step $STOP_AT} $resume
