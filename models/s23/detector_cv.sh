#!/bin/bash
# Session 23 (issues 15 and 16): does a cross-view term on the detector's own peaks place them
# better than FAST alone? Session 22's `eval stereo` split showed the shipped detector's 1-px
# placement is what costs the real-image precision (aloe repeat@1 49%, SIFT 59%); FAST, its
# only teacher, repeats within 1 px 51% of the time. --consistency-weight W adds W x
# CrossViewCellLoss (train/policy.h): the reference frame's cell-wise softmax against the
# other four frames' logits warped by the ground-truth depth and pose.
# Arms, each models/s22/detector_640.sh's recipe (the shipped `c640_no_rl`: the session-21
# `cells` file + 600 steps x 16 sequences of the cell-wise FAST warm-up at 640x480, lr 1e-4
# cosine to 1e-5, seed 0, frozen BN after the first 10%) plus the term:
#   cv1 (W = 1), cv4 (W = 4). The control is c640_no_rl itself (same recipe, W = 0). At the
#   start the term is ~0.075 against the FAST term's ~0.64, so W = 0.25 (first tried) was
#   stopped at step 20 as too weak to move a peak FAST puts elsewhere.
#   WORK=/work/s21/cells BIN=/work/s23/bin/traqpoint nohup models/s23/detector_cv.sh > cv.log 2>&1 &
# WORK: rl_cells.sh's folder (runs/cells/model.tqp and the scenes). Resumes after a kill; the
# arms run side by side, one thread each. ARMS="name:weight ..." overrides the list.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/cells}"
bin="${BIN:-$root/build/bin/traqpoint}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
for spec in ${ARMS:-cv1:1 cv4:4}; do
  arm="${spec%%:*}" weight="${spec#*:}"
  out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && continue
  resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "${SCENES:-$work/scenes/train_all}" --init "$work/runs/cells/model.tqp" \
    --out "$out" --steps "${STEPS:-600}" --batch 16 --height 480 --width 640 --lr 1e-4 --lr-min 1e-5 \
    --log-every 20 --ckpt-every 50 --seed 0 --threads 1 --workers 1 --quiet --bn frozen \
    --warmup-cells --supervised-only --consistency-weight "$weight" $resume > "$out.log" 2>&1 &
done
wait
