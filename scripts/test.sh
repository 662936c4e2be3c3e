#!/usr/bin/env bash
# The whole test suite on a fresh Debian 12 machine: install dependencies, build, run CTest.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bash "$root/scripts/install-deps.sh"
bash "$root/scripts/build.sh"
build="${TRAQPOINT_BUILD_DIR:-$root/build}"
cd "$build"
ctest --output-on-failure -j "${TRAQPOINT_JOBS:-$(nproc)}" --timeout 900 "$@"
