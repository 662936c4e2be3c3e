#!/bin/bash
# Restores session 16's long stage-2 runs into WORK on a machine without the session's scratch
# folder, so models/s16/long_stage2.sh resumes instead of retraining:
#   runs/ent4_s0: the checkpoint at step 2100 of 3000 (resume/ent4_s0, 1.5 MB);
#   runs/pre_s0:  the FAST prefix's state file (the prefix is done; ent4 has its own checkpoint);
#   runs/no_rl_s0: finished; its model is the shipped file (models/traqpoint-s.tqp), its
#                  config, metrics and summary are long/runs/no_rlx5_s0.
#   models/s16/long/restore.sh WORK && S14=... WORK=WORK models/s16/long_stage2.sh
# The scenes and the descriptor cache are re-created by the script (make-scenes, seed 0). The
# comparison also needs session 14's 600-step runs under S14 (models/s14/stage2.sh with
# VARIANTS="no_rl ent4" re-creates them).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
work="$(mkdir -p "$1" && cd "$1" && pwd)"
mkdir -p "$work/runs"
for r in ent4_s0 pre_s0; do
  if [ -e "$work/runs/$r/checkpoint.json" ]; then echo "kept $work/runs/$r"; continue; fi
  mkdir -p "$work/runs/$r" && cp "$here/resume/$r/"* "$work/runs/$r/"
done
if [ ! -f "$work/runs/no_rl_s0/model.tqp" ]; then
  mkdir -p "$work/runs/no_rl_s0"
  cp "$here/runs/no_rlx5_s0/"{config.json,metrics.jsonl,summary.json} "$work/runs/no_rl_s0/"
  cp "$root/models/traqpoint-s.tqp" "$work/runs/no_rl_s0/model.tqp"
fi
echo "restored into $work/runs"
