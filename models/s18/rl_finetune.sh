#!/bin/bash
# Session 18 (issue 16): RL as a fine-tuning of the converged FAST-supervised detector. Every
# earlier RL run started from a 120-step FAST prefix; the paper's RL starts after 5,500 steps of
# warm-up at batch 120. Here both arms start from the session-16 shipped file (git show
# 7343869:models/traqpoint-s.tqp: the session-14 descriptor and session 16's 3000-step `no_rl`
# detector, whose descriptor cache the session-14 folder holds), keep its detector (no
# --reset-detector) and
# train 600 more steps x 16 sequences on the session-14 scenes, seed 0, lr 1e-4 cosine to 1e-5:
#   ft_ent4:  the `ent4` recipe (frozen BN, set-loo x4, entropy x4), so the schedule's first
#             10% ramps the FAST weight 10 -> 0 and the RL weight 0.1 -> 1;
#   ft_no_rl: --supervised-only, the same steps of FAST supervision (same budget).
# Then `eval ablation` on the validation scenes (320x240, seed 500) with the shipped detector's
# own run folder beside them.
#   S14=/work/s14/t6 SHIPPED_RUN=/work/s16/long/cmp/no_rlx5_s0 WORK=/work/s18/ft models/s18/rl_finetune.sh
# Resumes after a kill (rerun it). ARMS="ft_ent4" trains one arm only.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
s14="$(cd "${S14:-/work/s14/t6}" && pwd)"
work="${WORK:-/work/s18/ft}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work/runs"
export GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=2147483647
recipe="--bn frozen --credit set-loo --set-samples 4"
init="$work/s16_shipped.tqp"
[ -f "$init" ] || git -C "$root" show 7343869:models/traqpoint-s.tqp > "$init"
for arm in ${ARMS:-ft_ent4 ft_no_rl}; do
  out="$work/runs/$arm"
  [ -f "$out/model.tqp" ] && continue
  case "$arm" in
    ft_ent4) flags="--entropy-scale 4" ;;
    ft_no_rl) flags="--supervised-only" ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
  resume=""
  [ -f "$out/checkpoint.pt" ] && resume="--resume"
  # shellcheck disable=SC2086
  "$bin" train-policy --data "$s14/scenes/train" --init "$init" \
    --out "$out" --steps 600 --batch 16 --lr 1e-4 --lr-min 1e-5 --log-every 20 \
    --ckpt-every 50 --desc-cache "$s14/desc_cache" --seed 0 --threads "${THREADS:-1}" \
    --workers 1 --quiet $recipe $flags $resume > "$out.log" 2>&1
done
[ -n "${ARMS:-}" ] && exit 0
runs=("$work/runs/ft_ent4" "$work/runs/ft_no_rl")
[ -n "${SHIPPED_RUN:-}" ] && runs+=("$SHIPPED_RUN")
[ -f "$work/eval/val/summary.json" ] || "$bin" eval ablation --runs "${runs[@]}" \
  --scenes "$s14/scenes/val" --out "$work/eval/val" --quiet
