#!/bin/bash
# Session 21 (issue 16): RL from a detector whose softmax already peaks at corners. Every RL
# run so far started from an MSE-supervised FAST map; `--warmup-cells` (session 20) trains a
# per-8x8-block softmax instead, so the policy's samples start on corners.
#   1. the `cells` arm of models/s20/detector_cells.sh (session 20's recipe: the session-18
#      file + 1500 steps x 16 of the cell-wise FAST warm-up), in WORK/runs/cells;
#   2. from it, 600 steps x 16 sequences (seq-len 5, 320x240, lr 1e-4 cosine to 1e-5,
#      seed 0, frozen BN) of
#        c_ent4:  the `ent4` RL recipe (set-loo x4, entropy x4), its first 10% ramping the
#                 cell-wise FAST weight 10 -> 0 (--warmup-cells);
#        c_no_rl: the same steps of the cell-wise FAST warm-up alone (the control);
#   3. `eval ablation` on the val640 validation scenes (VAL640: a make-scenes folder, seed
#      500) with `cells` and the shipped file beside them.
#   WORK=/work/s21/cells VAL640=/work/s21/nms/scenes/val640 nohup models/s21/rl_cells.sh > rl.log 2>&1 &
# Rerun after a kill: every run resumes from its checkpoint. Cost measured in session 21 on
# 2 cores shared with a test suite, before --desc-cache was added here: c_ent4 10 s a step,
# c_no_rl 2 s, the cells arm 0.7-1.5 s. The cache (shared by both arms, about 1.2 MB a frame,
# up to 7200 frames) should cut the RL arm's descriptor forwards once it fills; untimed. So
# run it in the background early in a session.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/cells}"
bin="${BIN:-$root/build/bin/traqpoint}"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
WORK="$work" ARMS=cells BIN="$bin" bash "$root/models/s20/detector_cells.sh"
scenes="${SCENES:-$work/scenes/train_all}"
init="$work/runs/cells/model.tqp"
train() {  # arm flags...
  local arm="$1"; shift
  local out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-policy --data "$scenes" --init "$init" --out "$out" --steps 600 --batch 16 \
    --height 240 --width 320 --lr 1e-4 --lr-min 1e-5 --log-every 20 --ckpt-every 50 \
    --seed 0 --threads 1 --workers 1 --quiet --bn frozen --warmup-cells \
    --desc-cache "$work/desc_cache" "$@" $resume \
    > "$out.log" 2>&1
}
train c_ent4 --credit set-loo --set-samples 4 --entropy-scale 4 &
p1=$!
train c_no_rl --supervised-only &
p2=$!
wait $p1 $p2
val="${VAL640:?VAL640: the val640 validation scenes (make-scenes seed 500)}"
control="$work/runs/q_sig2"
if [ ! -f "$control/model.tqp" ]; then
  mkdir -p "$control" && cp "$root/models/s19/runs/q_sig2/config.json" "$control/" &&
    cp "$root/models/traqpoint-s.tqp" "$control/model.tqp"
fi
[ -f "$work/eval/val640/summary.json" ] ||
  "$bin" eval ablation --runs "$work/runs/c_ent4" "$work/runs/c_no_rl" "$work/runs/cells" \
    "$control" --scenes "$val" --out "$work/eval/val640" --threads 2 --quiet
grep -v '^|--' "$work/eval/val640/summary.md"
