#!/bin/bash
# Session 16: the keypoints' subpixel mode, chosen on the VALIDATION data only
# (scripts/validate-stage1.sh: generated validation scenes at 640x480, slambook2 RGB-D pairs,
# aloe stereo, the demo pairs), with the shipped model, SIFT and ORB in the same commands:
# --subpixel softargmax (the reference's, the default) against --subpixel parabola.
#   WORK=/work/s16/subpixel SCENES=/work/s14/scenes/val640 models/s16/subpixel.sh
# SCENES (optional) is an existing make-scenes folder of the validation scenes (seed 500) to
# link instead of generating it again. MODEL (default models/traqpoint-s.tqp): the file to test;
# session 16 ran it on the session-14 file, git show a6ba8b5:models/traqpoint-s.tqp.
# Tables: WORK/<mode>/val_eval/stage1/*/summary.md.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-/work/s16/subpixel}"
shared="${SHARED:-$root/../shared/data}"
for mode in softargmax parabola; do
  mkdir -p "$work/$mode/scenes"
  if [ -n "${SCENES:-}" ] && [ ! -e "$work/$mode/scenes/val640" ]; then
    ln -s "$(cd "$SCENES" && pwd)" "$work/$mode/scenes/val640"
  fi
  EVAL_FLAGS="--subpixel $mode" THREADS="${THREADS:-2}" bash "$root/scripts/validate-stage1.sh" \
    "$work/$mode" "$shared" "shipped=${MODEL:-$root/models/traqpoint-s.tqp}" > "$work/$mode.log"
  echo "== $mode"
  for t in scenes slambook2 aloe; do
    grep -E '^\| (shipped|sift) ' "$work/$mode/val_eval/stage1/$t/summary.md" | sed "s/^/$t /"
  done
  grep -E 'traqpoint|sift' "$work/$mode/val_eval/stage1/demo_shipped/summary.txt"
done
