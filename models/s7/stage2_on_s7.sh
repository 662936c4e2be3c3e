#!/usr/bin/env bash
# Stage 2 on the session-7 descriptor (fresh seeded policy), session-5 recipe; NAME EXTRA_FLAGS.
# Run from a folder with scenes/train (make-scenes --scenes 64 --frames 20 --seed 0 --width 320
# --height 240) next to it; desc_cache_s7 must be fresh: the descriptor cache is keyed by frame
# and size only, so a cache filled with another descriptor would be silently reused.
cd "${S2_WORK:-/work/s7/s2}"
name=$1; shift
RESUME=""; [ -f runs/$name/checkpoint.json ] && RESUME="--resume"
exec "${TRAQPOINT_BIN:-traqpoint}" train-policy --data scenes/train --init /work/main/models/traqpoint-s.tqp \
  --reset-detector --out runs/$name --steps 600 --batch 16 --lr 5e-4 --lr-min 1e-5 --log-every 20 \
  --ckpt-every 50 --desc-cache desc_cache_s7 --seed 0 --threads 1 --workers 1 --quiet \
  --bn frozen --pretrain-steps 120 $RESUME "$@"
