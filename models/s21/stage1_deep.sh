#!/bin/bash
# Session 21 (issue 15 item 2: "widen or deepen the preset if that measurably helps"): a
# deeper backbone grown from the shipped file, against the same training of the shipped file.
#   deep: `traqpoint deepen models/traqpoint-s.tqp --depths 1,1,2,1` (one more ConvNeXt block in
#         the third stage, identity-initialised: layer scale 1e-6, so it starts as the
#         shipped model; 342k parameters instead of 306k), then stage 1;
#   ctrl: the shipped file, the same stage 1.
# Stage 1 for both: STEPS (2000) x 4 pairs at 640x480, AdamW 2e-4 cosine to 1e-5 (a warm
# restart, as models/s17), seed 21, 2048 matches per pair, on models/s13's 600 generated
# scenes (SCENES: an existing copy, else scripts/train-scenes.sh makes them, 11 min).
# The detector does not train in stage 1, so both files keep the shipped detector.
#   WORK=/work/s21/deep SCENES=/work/s21/cells/scenes/train_all nohup models/s21/stage1_deep.sh > deep.log 2>&1 &
# The arms train side by side at 1 thread each. Rerun after a kill: each resumes.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s21/deep}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
scenes="${SCENES:-$work/scenes/train_all}"
bash "$root/scripts/train-scenes.sh" "$scenes" "$bin"
shipped="$work/shipped.tqp"  # the file of session 19 (the shipped one when this ran)
[ -f "$shipped" ] || git -C "$root" show 84fcad3:models/traqpoint-s.tqp > "$shipped"
[ -f "$work/deep_init.tqp" ] ||
  "$bin" deepen "$shipped" --depths 1,1,2,1 --seed 0 -o "$work/deep_init.tqp"
train() {  # arm init
  local out="$work/runs/$1"
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" train-descriptor --data "$scenes" --init "$2" --out "$out" --steps "${STEPS:-2000}" \
    --batch 4 --height 480 --width 640 --max-matches 2048 --lr 2e-4 --lr-min 1e-5 \
    --log-every 50 --ckpt-every 100 --seed 21 --threads "${THREADS:-1}" --workers 1 --quiet \
    ${STOP_AT:+--stop-at-step $STOP_AT} $resume > "$out.log" 2>&1
}
pids=()
for arm in ${ARMS:-deep ctrl}; do
  case "$arm" in
    deep) train deep "$work/deep_init.tqp" & ;;
    ctrl) train ctrl "$shipped" & ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
