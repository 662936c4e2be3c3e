#!/bin/bash
# Session 24: the reward terms of fixed models on the same training sequences. For each
# NAME=MODEL, 20 steps of the sa_ent4 recipe (rl_sa.sh) with a learning rate of 1e-12 (the
# weights do not move) and seed 7, so every model samples from the same 320 sequences; the
# two metrics rows (steps 1-10, 11-20) give mean_reward, visible_fraction, in_view_fraction,
# rank_part and dist_part.
#   WORK=/work/s24/diag SCENES=/work/s21/cells/scenes/train_all DESC_CACHE=/work/s21/cells/desc_cache \
#     models/s24/reward_diag.sh start=<shipped file> sa_no_rl=... sa_ent4=...
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:?WORK: output folder}"
bin="${BIN:-$root/build/bin/traqpoint}"
mkdir -p "$work"
for spec in "$@"; do
  name="${spec%%=*}" model="${spec#*=}"
  out="$work/$name"
  [ -f "$out/model.tqp" ] && continue
  "$bin" train-policy --data "${SCENES:?SCENES: training scenes}" --init "$model" --out "$out" \
    --steps 20 --batch 16 --height 240 --width 320 --lr 1e-12 --lr-min 1e-12 --log-every 10 \
    --ckpt-every 100 --seed 7 --threads 1 --workers 1 --quiet --bn frozen --warmup-cells \
    ${DESC_CACHE:+--desc-cache "$DESC_CACHE"} --credit set-loo --set-samples 4 \
    --entropy-scale 4 > "$out.log" 2>&1
done
for spec in "$@"; do
  name="${spec%%=*}"
  python3 - "$work/$name/metrics.jsonl" "$name" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    d = json.loads(line)
    print(sys.argv[2], d["step"], *(f"{k} {d.get(k, float('nan')):.3f}" for k in
          ("mean_reward", "visible_fraction", "in_view_fraction", "rank_part", "dist_part")))
PY
done
