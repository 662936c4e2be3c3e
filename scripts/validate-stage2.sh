#!/usr/bin/env bash
# Chooses stage-2 hyper-parameters on generated VALIDATION scenes (seed 500), never on the
# evaluation sets: trains one stage-2 run per candidate from the same stage-1 descriptor with
# the ablation's budget, then evaluates them side by side (AKTL, ATE/MTE, pose AUC).
#
#   scripts/validate-stage2.sh WORK_DIR NAME="FLAGS" [NAME="FLAGS" ...]
#   e.g. scripts/validate-stage2.sh /work no_rl="--supervised-only" loo4="--credit set-loo --set-samples 4"
#
# WORK_DIR receives scenes/{train,val}, val_runs/NAME and val_eval/. Every run resumes.
# Environment: TRAQPOINT_BIN, S1_MODEL (default models/traqpoint-s.tqp: its descriptor is
# stage 1's and --reset-detector restores stage 1's initial detector), S2_STEPS (600),
# S2_BATCH (16), S2_FLAGS (flags every candidate shares; default the session-5 recipe
# "--bn frozen --pretrain-steps 120"), PARALLEL (2 runs at once, 1 thread each), VAL_OUT
# (default WORK_DIR/val_eval/candidates).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mkdir -p "$1" && cd "$1" && pwd)"
shift
bin="${TRAQPOINT_BIN:-$root/build/bin/traqpoint}"
s1_model="${S1_MODEL:-$root/models/traqpoint-s.tqp}"
s2_steps="${S2_STEPS:-600}"
s2_batch="${S2_BATCH:-16}"
s2_flags="${S2_FLAGS:---bn frozen --pretrain-steps 120}"
parallel="${PARALLEL:-2}"

[ -f "$work/scenes/train/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/train" --scenes 64 --frames 20 --seed 0 \
    --width 320 --height 240 --quiet
[ -f "$work/scenes/val/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/val" --scenes 4 --frames 20 --seed 500 \
    --width 320 --height 240 --trajectories orbit forward pan --quiet

runs=()
running=0
for spec in "$@"; do
  name="${spec%%=*}"
  flags="${spec#*=}"
  out="$work/val_runs/$name"
  runs+=("$out")
  [ -f "$out/model.tqp" ] && continue
  resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  mkdir -p "$work/val_runs"
  # shellcheck disable=SC2086
  "$bin" train-policy --data "$work/scenes/train" --init "$s1_model" --reset-detector \
    --out "$out" --steps "$s2_steps" --batch "$s2_batch" --lr 5e-4 --lr-min 1e-5 \
    --log-every 20 --ckpt-every 50 --desc-cache "$work/desc_cache" --seed 0 --threads 1 \
    --workers 1 --quiet $resume $s2_flags $flags > "$out.log" 2>&1 &
  running=$((running + 1))
  if [ "$running" -ge "$parallel" ]; then wait -n; running=$((running - 1)); fi
done
wait

"$bin" eval ablation --runs "${runs[@]}" --scenes "$work/scenes/val" --baselines "" \
  --out "${VAL_OUT:-$work/val_eval/candidates}" --quiet
