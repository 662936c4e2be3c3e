#!/bin/bash
# Session 18: stage 1 with local negatives (train-descriptor --local-negatives 1), the A/B
# against models/s17's stage-1 continuation.
#   WORK=/work/s18 SCENES=/work/s13/scenes/train_all THREADS=1 nohup models/s18/stage1_local.sh > s1_local.log 2>&1 &
# It branches from that run's committed step-3400 state (models/s17/s1_more/: checkpoint,
# optimiser, schedule) and runs its recipe to step 6000 (same seed, scenes, pairs and
# learning rates) with one change: each match also competes with the 8 cells one cell (4 px)
# around it in both images. The arm without it is models/s17/stage1_more.sh itself.
# Resume: run the script again (WORK/runs/s1_local holds the checkpoint); STOP_AT=N pauses.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s18}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
scenes="$work/scenes/train_all"
if [ -n "${SCENES:-}" ] && [ ! -e "$scenes" ]; then
  mkdir -p "$work/scenes" && ln -s "$(cd "$SCENES" && pwd)" "$scenes"
fi
bash "$root/scripts/train-scenes.sh" "$scenes" "$bin"
run="$work/runs/s1_local"
saved="$root/models/s17/s1_more"
if [ ! -f "$run/checkpoint.pt" ]; then
  mkdir -p "$run" && cp "$saved/"{checkpoint.pt,checkpoint.json,config.json,metrics.jsonl} "$run/"
fi
# --init is read only at step 0; the branch takes its weights from the checkpoint.
init="$work/s16_shipped.tqp"
[ -f "$init" ] || git -C "$root" show 4b3129d:models/traqpoint-s.tqp > "$init"
exec "$bin" train-descriptor --data "$scenes" --init "$init" \
  --out "$run" --steps 6000 --batch 4 --height 480 --width 640 --max-matches 2048 \
  --lr 2e-4 --lr-min 1e-5 --log-every 50 --ckpt-every 100 --seed 17 --threads "${THREADS:-1}" \
  --workers 1 --quiet --local-negatives 1 ${STOP_AT:+--stop-at-step $STOP_AT} --resume
