#!/bin/bash
# Restores session 16's finished long no_rl run into WORK on a machine without the session's
# scratch folder, so that models/s16/long_stage2.sh does not train it again:
#   runs/no_rl_s0: its model is the shipped file (models/traqpoint-s.tqp); its config, metrics
#                  and summary are long/runs/no_rlx5_s0.
#   models/s16/long/restore.sh WORK && S14=... WORK=WORK models/s16/long_stage2.sh
# The script then re-creates the scenes, the descriptor cache and the shared 120-step FAST
# prefix (runs/pre_s0), and trains ent4 from it (3000 steps, about 1.6 h on 1 thread; its
# finished run folder, without the model, is long/runs/ent4x5_s0). The comparison also needs
# session 14's 600-step runs under S14 (models/s14/stage2.sh with VARIANTS="no_rl ent4"
# re-creates them).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
work="$(mkdir -p "$1" && cd "$1" && pwd)"
mkdir -p "$work/runs"
if [ ! -f "$work/runs/no_rl_s0/model.tqp" ]; then
  mkdir -p "$work/runs/no_rl_s0"
  cp "$here/runs/no_rlx5_s0/"{config.json,metrics.jsonl,summary.json} "$work/runs/no_rl_s0/"
  cp "$root/models/traqpoint-s.tqp" "$work/runs/no_rl_s0/model.tqp"
fi
echo "restored into $work/runs"
