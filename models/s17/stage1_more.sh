#!/bin/bash
# Session 17: more stage 1 for the shipped descriptor (issue 15 item 1), spread over sessions.
#   WORK=/work/s17 THREADS=2 nohup models/s17/stage1_more.sh > s1_more.log 2>&1 &
# 6000 steps x 4 pairs at 640x480 from the shipped file (the session-16 file: the descriptor
# of models/s13's 6000-step run, the FAST-supervised detector of models/s16), AdamW 2e-4
# cosine to 1e-5 (a warm restart of that run's schedule, which had reached 1e-5), seed 17,
# 2048 matches per pair, on models/s13's 600 generated scenes x 12 frames (SCENES: an
# existing copy of them, e.g. /work/s13/scenes/train_all, else they are re-created here,
# about 7 min, with the textures of `scripts/install-deps.sh --photos`).
# Only the descriptor branch trains, so the run's model.tqp keeps the shipped detector.
# Resume: the run folder WORK/runs/s1_more; on a machine without it the committed state in
# models/s17/s1_more/ (checkpoint, config, metrics) is copied there first. STOP_AT=N pauses
# at step N (a checkpoint, no model.tqp); `kill -INT` also stops it at a checkpoint.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s17}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
scenes="$work/scenes/train_all"
if [ -n "${SCENES:-}" ] && [ ! -e "$scenes" ]; then
  mkdir -p "$work/scenes" && ln -s "$(cd "$SCENES" && pwd)" "$scenes"
fi
bash "$root/scripts/train-scenes.sh" "$scenes" "$bin"
run="$work/runs/s1_more"
saved="$root/models/s17/s1_more"
if [ ! -f "$run/checkpoint.pt" ] && [ -f "$saved/checkpoint.pt" ]; then
  mkdir -p "$run" && cp "$saved/"{checkpoint.pt,checkpoint.json,config.json,metrics.jsonl} "$run/"
fi
# The file the run starts from: the shipped file of session 16 (its weights are read only at
# step 0; a resumed run takes them from the checkpoint).
init="$work/s16_shipped.tqp"
[ -f "$init" ] || git -C "$root" show 4b3129d:models/traqpoint-s.tqp > "$init"
resume=""
[ -f "$run/checkpoint.pt" ] && resume="--resume"
exec "$bin" train-descriptor --data "$scenes" --init "$init" \
  --out "$run" --steps 6000 --batch 4 --height 480 --width 640 --max-matches 2048 \
  --lr 2e-4 --lr-min 1e-5 --log-every 50 --ckpt-every 100 --seed 17 --threads "${THREADS:-2}" \
  --workers 1 --quiet ${STOP_AT:+--stop-at-step $STOP_AT} $resume
