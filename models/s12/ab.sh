#!/bin/bash
# Session 12: does mixing warped photo pairs into stage 1 help? Two arms from the shipped model,
# same recipe/seed/steps; B replaces 30% of the pairs by warped photos (demo photos held out).
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
cd /work/s12
run() {
  local name=$1; shift
  local resume=""; [ -f runs/$name/checkpoint.pt ] && resume="--resume"
  ./bin_hom train-descriptor --data /work/s7/scenes/train640 --init /work/main/models/traqpoint-s.tqp \
    --out runs/$name --steps 500 --batch 4 --height 480 --width 640 --max-matches 2048 \
    --lr 3e-4 --lr-min 1e-5 --log-every 20 --ckpt-every 50 --seed 7 --threads 1 --workers 1 --quiet $resume "$@" \
    > runs/$name.log 2>&1
}
mkdir -p runs
run scenes &
run hom30 --homography-fraction 0.3 &
wait
