#!/usr/bin/env bash
# The main job on a fresh Debian 12 machine: install dependencies, build, run the demo.
# Extra arguments go to `traqpoint demo` (see `build/bin/traqpoint demo --help`).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bash "$root/scripts/install-deps.sh"
bash "$root/scripts/build.sh" --target traqpoint
build="${TRAQPOINT_BUILD_DIR:-$root/build}"
exec "$build/bin/traqpoint" demo --out "${TRAQPOINT_OUT:-$root/out/demo}" "$@"
