#!/bin/bash
# Session 12: stage 1 at VGA for 12000 steps (the issue-15 run that spans sessions; --resume).
# Data: 600 generated scenes x 12 frames (train640 seed 0 = a/, 400 new scenes seed 1 = b/).
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
cd /work/s12
RESUME=""; [ -f runs/s1_long/checkpoint.pt ] && RESUME="--resume"
exec ./bin_hom train-descriptor --data scenes/train_all --init /work/main/models/traqpoint-s.tqp \
  --out runs/s1_long --steps 12000 --batch 4 --height 480 --width 640 --max-matches 2048 \
  --lr 3e-4 --lr-min 1e-5 --log-every 50 --ckpt-every 100 --seed 12 --threads ${THREADS:-2} \
  --workers 1 --quiet $RESUME
