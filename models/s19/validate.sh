#!/bin/bash
# Session 19: validation of the detector arms of models/s19/detector_sigma.sh (same
# descriptor as the shipped file, so only the keypoints differ), on the validation data only:
# scripts/validate-stage1.sh (generated validation pairs, slambook2, aloe, the demo pairs) and
# models/s19/repeatability.py (the demo pairs' repeatability at 1 / 1.5 / 3 px).
#   WORK=/work/s19/sigma SHARED=/work/shared/data models/s19/validate.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s19/sigma}"
shared="${SHARED:-$root/../shared/data}"
bash "$root/scripts/validate-stage1.sh" "$work/val" "$shared" shipped="$work/init.tqp" \
  sig2="$work/runs/sig2/model.tqp" sig1="$work/runs/sig1/model.tqp"
/usr/bin/python3 "$root/models/s19/repeatability.py" "$work/val/demo_pairs" "$work/init.tqp" \
  "$work/runs/sig2/model.tqp" "$work/runs/sig1/model.tqp" sift fast | tee "$work/val/repeatability.txt"
