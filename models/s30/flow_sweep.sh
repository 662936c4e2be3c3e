#!/bin/bash
# Session 30: photometric match refinement (`--flow-window W`, pyramidal Lucas-Kanade from each
# match's point of image 0, starting at the matched keypoint of image 1) chosen on VALIDATION
# only: scripts/validate-stage1.sh (generated val640 pairs, slambook2, the chessboard rig, aloe,
# the demo pairs) once per window, SIFT and ORB refined by the same flag in the same commands.
#   WORK=/work/s30/flow SHARED=/work/shared/data models/s30/flow_sweep.sh
# Environment: CONFIGS, a list of W:LEVELS:MAX_SHIFT[:FB_MAX[:NORM]] ("0:2:4 15:2:4 25:2:4";
# W = 0 is the run without refinement; FB_MAX, --flow-fb-max, 0 when not given; NORM = 1 adds
# --flow-normalize), THREADS (2), MODEL (the shipped file). Each config's folder is
# WORK/w<W>_l<LEVELS>_s<MAX_SHIFT>, with _fb<FB_MAX> when FB_MAX is not 0 and _n with NORM.
# Then: models/s30/flow_table.py WORK
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:?WORK}" && cd "$WORK" && pwd)"
shared="${SHARED:?SHARED}"
bin="${BIN:-$root/build/bin/traqpoint}"
model="${MODEL:-$root/models/traqpoint-s.tqp}"
first=""
for config in ${CONFIGS:-0:2:4 15:2:4 25:2:4}; do
  IFS=: read -r w levels shift fb norm <<< "$config"
  fb="${fb:-0}" norm="${norm:-0}"
  d="$work/w${w}_l${levels}_s${shift}"
  [ "$fb" = 0 ] || d="${d}_fb$fb"
  [ "$norm" = 0 ] || d="${d}_n"
  mkdir -p "$d"
  # The scenes and the rig pairs are made once and shared.
  if [ -n "$first" ]; then
    [ -e "$d/scenes" ] || ln -s "$first/scenes" "$d/scenes"
    [ -e "$d/rig" ] || ln -s "$first/rig" "$d/rig"
  fi
  flags=""
  [ "$w" = 0 ] || flags="--flow-window $w --flow-levels $levels --flow-max-shift $shift --flow-fb-max $fb"
  [ "$norm" = 0 ] || flags="$flags --flow-normalize"
  EVAL_FLAGS="$flags" THREADS="${THREADS:-2}" TRAQPOINT_BIN="$bin" \
    bash "$root/scripts/validate-stage1.sh" "$d" "$shared" "shipped=$model" > "$d/log.txt" 2>&1
  first="${first:-$d}"
done
/usr/bin/python3 "$root/models/s30/flow_table.py" "$work" | tee "$work/flow_sweep.md"
