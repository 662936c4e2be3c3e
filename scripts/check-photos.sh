#!/usr/bin/env bash
# Refuses to go on unless the scene generator sees the photo library that the committed
# validation tables and training runs were made with (372 photos from 11 Debian packages,
# `scripts/install-deps.sh --photos`): with fewer photos the same seeds give other scenes.
#   scripts/check-photos.sh TRAQPOINT_BIN [EXPECTED]
set -euo pipefail
bin="$1"
want="${2:-372}"
have="$("$bin" make-scenes --list-photos | awk '$1 == "#" && $2 == "total" {print $3}')"
if [ "$have" != "$want" ]; then
  echo "error: the scene generator finds ${have:-no} photos, not $want: generated scenes would" \
       "differ from the committed ones. Run: bash scripts/install-deps.sh --photos" >&2
  exit 1
fi
