#!/usr/bin/env bash
# Stage 1 at VGA on 200 scenes x 12 frames textured with 372 photos (session 7).
cd /work/s7
RESUME=""; [ -f runs/s1_vga/config.json ] && RESUME="--resume"
exec ./traqpoint_s1bin train-descriptor --data scenes/train640 --init /work/main/models/traqpoint-s.tqp \
  --out runs/s1_vga --steps 1600 --batch 4 --height 480 --width 640 --max-matches 2048 \
  --lr 3e-4 --lr-min 1e-5 --log-every 20 --ckpt-every 50 --seed 7 --threads 2 --workers 1 $RESUME
