#!/usr/bin/env bash
# Configures and builds TraqPoint-C++ in Release into ./build (or $TRAQPOINT_BUILD_DIR).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${TRAQPOINT_BUILD_DIR:-$root/build}"
jobs="${TRAQPOINT_JOBS:-$(nproc)}"
gen=()
command -v ninja >/dev/null && gen=(-G Ninja)
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release
fi
cmake --build "$build" -j "$jobs" "$@"
