#!/bin/bash
# Session 16: a wider keypoint branch (issue 15, item 2). traqpoint-s's detector has blocks of
# 4/8/16/32 channels and 8-channel heads; `--detector-dims 4,16,32,64` doubles the three coarse
# blocks and keeps the full-resolution one (the costly one at 640x480). `ent4` and `no_rl`,
# seed 0, are trained with the Table-6 recipe of models/s14 (600 steps x 16 sequences at
# 320x240, set-loo x4, frozen BN, a 120-step FAST prefix of their own) on the shipped
# descriptor, then compared with session 14's 4/8/16/32 runs of the same recipe and seed on
# the VALIDATION data only: the generated validation scenes at 320x240 (`eval ablation`) and
# the stage-1 validation sets at 640x480 (scripts/validate-stage1.sh), the shipped model, SIFT
# and ORB in the same commands.
#   S14=/work/s14/t6 WORK=/work/s16/wide models/s16/wide_detector.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
s14="$(cd "${S14:-/work/s14/t6}" && pwd)"
work="${WORK:-/work/s16/wide}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs" "$work/cmp"
[ -e "$work/scenes" ] || ln -s "$s14/scenes" "$work/scenes"
[ -e "$work/desc_cache" ] || ln -s "$s14/desc_cache" "$work/desc_cache"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
TRAQPOINT_BIN="$bin" S1_MODEL="$root/models/traqpoint-s.tqp" \
  S2_FLAGS="--bn frozen --pretrain-steps 120 --credit set-loo --set-samples 4 --detector-dims 4,16,32,64" \
  VARIANTS="ent4 no_rl" SEEDS=0 TRAIN_ONLY=1 bash "$root/scripts/ablation.sh" "$work"
for v in ent4 no_rl; do
  [ -e "$work/cmp/${v}_s0" ] || ln -s "$s14/runs/${v}_s0" "$work/cmp/${v}_s0"
  [ -e "$work/cmp/${v}w_s0" ] || ln -s "$work/runs/${v}_s0" "$work/cmp/${v}w_s0"
done
[ -f "$work/scenes/val/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val" --scenes 4 --frames 20 --seed 500 \
    --width 320 --height 240 --trajectories orbit forward pan --quiet
[ -f "$work/val_eval/summary.json" ] || "$bin" eval ablation \
  --runs "$work/cmp/ent4_s0" "$work/cmp/ent4w_s0" "$work/cmp/no_rl_s0" "$work/cmp/no_rlw_s0" \
  --scenes "$work/scenes/val" --out "$work/val_eval" --quiet
cat "$work/val_eval/summary.md"
mkdir -p "$work/vga/scenes"
[ -e "$work/vga/scenes/val640" ] || [ -z "${SCENES:-}" ] || ln -s "$(cd "$SCENES" && pwd)" "$work/vga/scenes/val640"
THREADS="${THREADS:-2}" bash "$root/scripts/validate-stage1.sh" "$work/vga" "$shared" \
  "shipped=${MODEL:-$root/models/traqpoint-s.tqp}" "ent4=$work/cmp/ent4_s0/model.tqp" \
  "ent4w=$work/cmp/ent4w_s0/model.tqp" "no_rl=$work/cmp/no_rl_s0/model.tqp" \
  "no_rlw=$work/cmp/no_rlw_s0/model.tqp"
for t in scenes slambook2 aloe; do cat "$work/vga/val_eval/stage1/$t/summary.md"; done
# The wider no_rl detector with --subpixel parabola (its map is sharper than the shipped one's).
mkdir -p "$work/vga_parabola/scenes"
[ -e "$work/vga_parabola/scenes/val640" ] || [ -z "${SCENES:-}" ] ||
  ln -s "$(cd "$SCENES" && pwd)" "$work/vga_parabola/scenes/val640"
EVAL_FLAGS="--subpixel parabola" THREADS="${THREADS:-2}" bash "$root/scripts/validate-stage1.sh" \
  "$work/vga_parabola" "$shared" "no_rlw=$work/cmp/no_rlw_s0/model.tqp"
for t in scenes slambook2 aloe; do cat "$work/vga_parabola/val_eval/stage1/$t/summary.md"; done
