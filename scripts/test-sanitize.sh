#!/usr/bin/env bash
# Tests under AddressSanitizer + UndefinedBehaviorSanitizer (gcc or clang; docs/robustness.md).
#
#   scripts/test-sanitize.sh           the CI subset, in ./build-asan-ci: the torch-free layers
#                                      (util, geometry, data: the pickle interpreter, npy/npz,
#                                      scene_info, the COLMAP/KITTI/TUM/pair/frames readers, the
#                                      scene generator) at -O1, their unit tests and the
#                                      replay of the saved pickle and npy fuzz inputs
#   scripts/test-sanitize.sh --full    everything, in ./build-asan (RelWithDebInfo): the whole
#                                      CTest suite and all six fuzz replays
#
# Extra arguments go to ctest. TRAQPOINT_ASAN_BUILD_DIR overrides the build folder.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
jobs="${TRAQPOINT_JOBS:-$(nproc)}"
mode=subset
if [ "${1:-}" = "--full" ]; then mode=full; shift; fi
gen=()
command -v ninja >/dev/null && gen=(-G Ninja)
if [ "$mode" = full ]; then
  build="${TRAQPOINT_ASAN_BUILD_DIR:-$root/build-asan}"
  flags=()
  targets=()
  tests=()
else
  build="${TRAQPOINT_ASAN_BUILD_DIR:-$root/build-asan-ci}"
  # -O1 -g1: half the compile time of -O2 -g, and ASan's reports keep file:line.
  flags=(-DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG"
         -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG")
  targets=(--target util_tests data_tests replay_pickle replay_npy)
  tests=(-R '^((util|data)/|fuzz_replay/(pickle|npy)$)')
fi
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" "${gen[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
        -DTRAQPOINT_SANITIZE=ON "${flags[@]}"
fi
start=$(date +%s)
cmake --build "$build" -j "$jobs" "${targets[@]}"
echo "sanitizer build ($mode): $(( $(date +%s) - start )) s"
cd "$build"
ctest --output-on-failure -j "$jobs" --timeout 1800 "${tests[@]}" "$@"
