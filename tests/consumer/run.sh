#!/usr/bin/env bash
# CTest's install/consumer: installs the build into a fresh prefix, builds tests/consumer
# against it with find_package(TraqPoint), runs it from a folder without models/ or
# TRAQPOINT_MODEL_DIR, then imports the installed Python module.
# Usage: run.sh BUILD_DIR WORK_DIR
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="$1"
work="$2"
rm -rf "$work"
mkdir -p "$work/cwd"
prefix="$work/prefix"
unset TRAQPOINT_MODEL_DIR
cmake --install "$build" --prefix "$prefix" > "$work/install.log"
gen=()
command -v ninja > /dev/null && gen=(-G Ninja)
cmake -S "$here" -B "$work/build" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" > "$work/configure.log"
cmake --build "$work/build" > "$work/build.log"
cd "$work/cwd"
"$work/build/consumer" "$prefix"
# The installed binary finds the installed model too.
"$prefix/bin/traqpoint" info | grep -F "model auto: $prefix/share/traqpoint/models" \
  > /dev/null || { echo "installed traqpoint: --model auto is not the installed model"; exit 1; }
pydir="$prefix/lib/python3/dist-packages"
if ls "$pydir"/traqpoint*.so > /dev/null 2>&1; then
  PYTHONPATH="$pydir" /usr/bin/python3 -c "
import sys, traqpoint
p = traqpoint.shipped_model_path()
assert p.startswith(sys.argv[1]), p
print('python: import traqpoint', traqpoint.__version__, 'model', p)
" "$prefix"
fi
echo "install/consumer: OK"
