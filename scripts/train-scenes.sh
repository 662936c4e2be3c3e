#!/usr/bin/env bash
# Makes the generated training scenes of the shipped model (models/s13 on) in DIR, unless they
# are there: DIR/a (200 scenes, seed 0) and DIR/b (400 scenes, seed 1), 12 frames each at
# 640x480, textured with the photos of `scripts/install-deps.sh --photos` (checked first).
# About 11 min at 1 thread.
#   scripts/train-scenes.sh DIR [TRAQPOINT_BIN]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
scenes="$1"
bin="${2:-$root/build/bin/traqpoint}"
[ -f "$scenes/a/manifest.json" ] && [ -f "$scenes/b/manifest.json" ] && exit 0
bash "$root/scripts/check-photos.sh" "$bin"
[ -f "$scenes/a/manifest.json" ] || "$bin" make-scenes --out "$scenes/a" --scenes 200 \
  --frames 12 --seed 0 --width 640 --height 480 --quiet
[ -f "$scenes/b/manifest.json" ] || "$bin" make-scenes --out "$scenes/b" --scenes 400 \
  --frames 12 --seed 1 --width 640 --height 480 --quiet
