#!/bin/bash
# Session 20: validation of the warm-up arms of models/s20/detector_cells.sh against the
# shipped file (session 19's q_sig2, the arms' control: same start, steps and data), on the
# validation data only: scripts/validate-stage1.sh (generated validation pairs, slambook2,
# aloe, the demo pairs), models/s19/repeatability.py (the demo pairs' repeatability at
# 1 / 1.5 / 3 px) and `eval ablation` on the generated validation scenes (VO, AKTL).
#   WORK=/work/s20/cells SHARED=/work/shared/data models/s20/validate.sh       (round 1)
#   WORK=/work/s20/cells SHARED=/work/shared/data ARMS="mix003 mix01 mix03" VAL=val2 \
#     models/s20/validate.sh                                                   (round 2)
# The tables go to WORK/VAL (default val); copies are in models/s20/val/.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s20/cells}"
shared="${SHARED:-$root/../shared/data}"
bin="${BIN:-$root/build/bin/traqpoint}"
val="$work/${VAL:-val}"
specs=("shipped=$root/models/traqpoint-s.tqp")
files=("$root/models/traqpoint-s.tqp")
# The control as a run folder for `eval ablation`: session 19's q_sig2 config with the
# shipped file (which is that arm's model.tqp).
control="$work/runs/q_sig2"
if [ ! -f "$control/model.tqp" ]; then
  mkdir -p "$control" && cp "$root/models/s19/runs/q_sig2/config.json" "$control/" &&
    cp "$root/models/traqpoint-s.tqp" "$control/model.tqp"
fi
runs=("$control")
for arm in ${ARMS:-cells rep cells_rep}; do
  [ -f "$work/runs/$arm/model.tqp" ] || continue
  specs+=("$arm=$work/runs/$arm/model.tqp")
  files+=("$work/runs/$arm/model.tqp")
  runs+=("$work/runs/$arm")
done
bash "$root/scripts/validate-stage1.sh" "$val" "$shared" "${specs[@]}"
/usr/bin/python3 "$root/models/s19/repeatability.py" "$val/demo_pairs" "${files[@]}" sift fast |
  tee "$val/repeatability.txt"
if [ ! -f "$val/ablation/summary.json" ]; then
  "$bin" eval ablation --runs "${runs[@]}" --scenes "$val/scenes/val640" \
    --out "$val/ablation" --quiet
fi
