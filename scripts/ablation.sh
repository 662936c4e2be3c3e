#!/usr/bin/env bash
# Trains the paper's Table 6 at small scale, several seeds per variant, then evaluates every
# run beside SIFT and ORB and reports the mean ± standard deviation over seeds. Every step
# resumes: rerun the script after a kill and it continues where it stopped (finished runs
# are skipped, killed ones --resume).
#
#   scripts/ablation.sh WORK_DIR [SHARED_DATA_DIR]
#
# WORK_DIR receives scenes/, runs/<variant>_s<seed>/ and eval/ (gigabytes of frames: keep it
# out of the repo). SHARED_DATA_DIR (e.g. ../shared/data) adds KITTI and ScanNet-sample
# evaluations. The tables: WORK_DIR/eval/seeds_{heldout,kitti,scannet}/summary.md.
# Environment: TRAQPOINT_BIN (default build/bin/traqpoint), S1_STEPS (2000), S2_STEPS (600),
# S2_BATCH (16 sequences per update), S2_FLAGS (stage-2 flags shared by every variant: the
# recipe; default "--bn frozen --pretrain-steps 120"), SEEDS (default "0 1 2"), PARALLEL
# (2 stage-2 runs at once, 1 thread each), VARIANTS (default "full no_rl pairwise match"; A+B
# combines two variants' flags, e.g. "pairwise+ent4" is --seq-len 2 --entropy-scale 4; rdN is
# --redetect-radius N),
# S1_MODEL (a model whose descriptor is used instead of training stage 1, e.g.
# models/traqpoint-s.tqp: stage 2 freezes the descriptor and --reset-detector gives every
# seed its own fresh detector).
# SHARED_PRETRAIN (default 1): when the recipe has --pretrain-steps P, each seed runs those P
# steps of FAST supervision once (runs/pre_s<seed>, paused with --stop-at-step) and every
# variant of that seed continues from a copy of it: the P steps do not depend on the variant
# (metrics rows identical), so this saves P train-mode steps per run and every variant of a
# seed starts its RL from the same detector. 0 trains each run from scratch. PREFIX_ONLY=1
# stops after the shared pretraining, TRAIN_ONLY=1 after the training (no evaluation: for
# candidates that are compared on validation scenes first).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mkdir -p "$1" && cd "$1" && pwd)"
shared="${2:-}"
bin="${TRAQPOINT_BIN:-$root/build/bin/traqpoint}"
s1_steps="${S1_STEPS:-2000}"
s2_steps="${S2_STEPS:-600}"
s2_batch="${S2_BATCH:-16}"
seeds="${SEEDS:-0 1 2}"
parallel="${PARALLEL:-2}"
variants="${VARIANTS:-full no_rl pairwise match}"
s2_flags="${S2_FLAGS:---bn frozen --pretrain-steps 120}"
s1_model="${S1_MODEL:-$work/runs/s1/model.tqp}"

# 1. Data: training scenes (seed 0), held-out scenes (seed 1000) for the evaluation.
[ -f "$work/scenes/train/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/train" --scenes 64 --frames 20 --seed 0 \
    --width 320 --height 240 --quiet
[ -f "$work/scenes/heldout/manifest.json" ] ||
  "$bin" make-scenes --out "$work/scenes/heldout" --scenes 6 --frames 20 --seed 1000 \
    --width 320 --height 240 --trajectories orbit forward pan --quiet

# Runs a training command unless its model exists; resumes a killed run.
train() {
  local out="$1"; shift
  [ -f "$out/model.tqp" ] && return 0
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  "$bin" "$@" --out "$out" $resume
}

# 2. Stage 1: the descriptor branch from random weights (no pretrained backbone exists here).
[ -n "${S1_MODEL:-}" ] || train "$work/runs/s1" train-descriptor --data "$work/scenes/train" --init traqpoint-s \
  --steps "$s1_steps" --batch 4 --lr 1e-3 --lr-min 1e-5 --log-every 20 --ckpt-every 100 \
  --seed 0 --quiet

# 3. Stage 2: every variant from the same stage-1 model with the same budget.
flags_of() {
  case "$1" in
    full) echo "" ;;
    pairwise) echo "--seq-len 2" ;;
    match) echo "--reward match" ;;
    no_rank) echo "--no-rank-reward" ;;
    no_dist) echo "--no-dist-reward" ;;
    no_rl) echo "--supervised-only" ;;
    credit_point) echo "--credit point" ;;
    paper) echo "" ;;
    seq3) echo "--seq-len 3" ;;
    seq7) echo "--seq-len 7" ;;
    n128) echo "--num-samples 128" ;;
    n512) echo "--num-samples 512" ;;
    ent4) echo "--entropy-scale 4" ;;
    ent16) echo "--entropy-scale 16" ;;
    rp3) echo "--rank-patch 3" ;;
    rp5) echo "--rank-patch 5" ;;
    rd[0-9]*) echo "--redetect-radius ${1#rd}" ;;
    *+*) local a b
      a="$(flags_of "${1%%+*}")" && b="$(flags_of "${1#*+}")" && echo "$a $b" ;;
    *) echo "unknown variant $1" >&2; return 1 ;;
  esac
}
pretrain="$(echo " $s2_flags " | sed -n 's/.* --pretrain-steps \([0-9][0-9]*\) .*/\1/p')"
shared_pretrain="${SHARED_PRETRAIN:-1}"
[ -n "$pretrain" ] && [ "$pretrain" -gt 0 ] || shared_pretrain=0
policy() {  # policy SEED OUT FLAGS...: one train-policy call of the ablation's budget
  local seed="$1" out="$2"; shift 2
  local resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  # shellcheck disable=SC2086
  "$bin" train-policy --data "$work/scenes/train" --init "$s1_model" --reset-detector \
    --out "$out" --steps "$s2_steps" --batch "$s2_batch" --lr 5e-4 --lr-min 1e-5 \
    --log-every 20 --ckpt-every 50 --desc-cache "$work/desc_cache" --seed "$seed" \
    --threads 1 --workers 1 --quiet $resume "$@"
}
# The shared prefix of a seed: P steps of the recipe, paused.
prefix() {
  local seed="$1" out="$work/runs/pre_s$1"
  if [ "$(sed -n 's/.*"step": *\([0-9]*\).*/\1/p' "$out/checkpoint.json" 2>/dev/null)" != "$pretrain" ]; then
    # shellcheck disable=SC2086
    policy "$seed" "$out" $s2_flags --stop-at-step "$pretrain" > "$out.log" 2>&1
  fi
}
# Copies the seed's prefix into a variant's fresh run folder (its index is rebuilt: the
# variant may use another --seq-len).
branch() {
  local seed="$1" out="$2"
  [ -f "$out/checkpoint.pt" ] && return 0
  rm -rf "$out.tmp" && cp -rL "$work/runs/pre_s$seed" "$out.tmp"  # -L: the prefix may be a link
  rm -f "$out.tmp/index.json" "$out.tmp/summary.json"
  mv "$out.tmp" "$out"
}

running=0
names=()
mkdir -p "$work/runs"
if [ "$shared_pretrain" = 1 ]; then
  for seed in $seeds; do
    prefix "$seed" &
    running=$((running + 1))
    if [ "$running" -ge "$parallel" ]; then wait -n; running=$((running - 1)); fi
  done
  wait
  running=0
  for seed in $seeds; do
    [ "$(sed -n 's/.*"step": *\([0-9]*\).*/\1/p' "$work/runs/pre_s$seed/checkpoint.json")" = "$pretrain" ] ||
      { echo "error: the shared pretraining of seed $seed failed: $work/runs/pre_s$seed.log" >&2; exit 1; }
  done
  [ "${PREFIX_ONLY:-0}" = 1 ] && { echo "shared pretraining done: $work/runs/pre_s*"; exit 0; }
fi
for v in $variants; do
  flags="$(flags_of "$v")"
  # "paper" and "credit_point" are the paper's estimator and plain per-point credit: they
  # do not take the shared recipe.
  recipe="$s2_flags"
  case "$v" in paper|credit_point) recipe="" ;; esac
  for seed in $seeds; do
    name="${v}_s${seed}"
    names+=("$name")
    out="$work/runs/$name"
    [ -f "$out/model.tqp" ] && continue
    [ "$shared_pretrain" = 1 ] && [ -n "$recipe" ] && branch "$seed" "$out"
    # shellcheck disable=SC2086
    policy "$seed" "$out" $recipe $flags > "$out.log" 2>&1 &
    running=$((running + 1))
    if [ "$running" -ge "$parallel" ]; then wait -n; running=$((running - 1)); fi
  done
done
wait
[ "${TRAIN_ONLY:-0}" = 1 ] && { echo "training done: $work/runs"; exit 0; }

# 4-5. Held-out generated sequences (AKTL, ATE/MTE) and pairs (pose AUC), every run at once;
# KITTI 00 frames 100-119 and the ScanNet sample with SHARED_DATA_DIR.
runs=()
for n in "${names[@]}"; do runs+=("$work/runs/$n"); done
TRAQPOINT_BIN="$bin" bash "$root/scripts/eval-table6.sh" "$work/eval" "$work/scenes/heldout" \
  ${shared:+"$shared"} -- "${runs[@]}"
echo "done: $work/eval"
