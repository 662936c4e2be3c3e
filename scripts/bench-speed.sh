#!/usr/bin/env bash
# Speed of two traqpoint binaries side by side on this machine: the network forward
# (`model-info`), extraction against SIFT (`bench extract`) and the training steps
# (`bench train`), each command run for BASE and NEW in turn, ROUNDS times, medians printed
# with the NEW/BASE speed-up. Both binaries see the same data, threads and machine load.
#
#   scripts/bench-speed.sh BASE_BIN NEW_BIN [ROUNDS=3] [--big]
#
# BASE_BIN: e.g. a build of an older commit (git worktree add /tmp/base REV && scripts/build.sh
# there); NEW_BIN: build/bin/traqpoint. --big adds traqpoint-b's forward at 640x480 (about a
# minute per run). Environment: THREADS (default 2).
set -euo pipefail
if [[ $# -lt 2 ]]; then
  sed -n '2,12p' "$0"
  exit 2
fi
base=$1 new=$2 rounds=${3:-3} big=0
[[ "${4:-}" == "--big" || "${3:-}" == "--big" ]] && big=1
[[ "$rounds" == "--big" ]] && rounds=3
threads=${THREADS:-2}
for b in "$base" "$new"; do
  [[ -x "$b" ]] || { echo "error: '$b' is not an executable" >&2; exit 2; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# name | command (BIN is replaced by the binary) | sed expression printing one number
cases=(
  "forward traqpoint-s 640x480 (ms)|BIN model-info --model auto --size 640x480 --runs 5 --threads $threads|s/.*median of [0-9]*: .*total \([0-9.]*\) ms.*/\1/p"
  "extract auto over the photos (x SIFT)|BIN bench extract --methods auto,sift --threads $threads --quiet|s/^auto  .* ms  \([0-9.]*\)x SIFT.*/\1/p"
  "stage-2 step, train-mode BN (steps/s)|BIN bench train --threads 1 --iters 6 --warmup 2 --max-matches 256|s/^stage 2 (.*): \([0-9.]*\) steps\/s.*/\1/p"
  "stage-2 step, frozen BN (steps/s)|BIN bench train --threads 1 --iters 6 --warmup 2 --max-matches 256 --bn frozen|s/^stage 2 (.*): \([0-9.]*\) steps\/s.*/\1/p"
  "stage-1 step 640x480 (steps/s)|BIN bench train --threads 1 --iters 3 --warmup 1 --height 480 --width 640 --max-matches 2048|s/^stage 1 (.*): \([0-9.]*\) steps\/s.*/\1/p"
)
if [[ $big == 1 ]]; then
  cases+=("forward traqpoint-b 640x480 (ms)|BIN model-info --model traqpoint-b --size 640x480 --runs 2 --threads $threads|s/.*median of [0-9]*: .*total \([0-9.]*\) ms.*/\1/p")
fi

for ((r = 1; r <= rounds; ++r)); do
  for i in "${!cases[@]}"; do
    IFS='|' read -r name cmd expr <<<"${cases[$i]}"
    for which in base new; do
      bin=$base
      [[ $which == new ]] && bin=$new
      out=$( (${cmd//BIN/$bin} 2>&1 || true) | sed -n "$expr" | head -1)
      [[ -n "$out" ]] || { echo "error: no figure from: ${cmd//BIN/$bin}" >&2; exit 1; }
      echo "$out" >>"$tmp/$i.$which"
    done
  done
  echo "round $r/$rounds done" >&2
done

printf '%-40s %10s %10s %9s\n' "figure (median of $rounds)" base new speed-up
for i in "${!cases[@]}"; do
  IFS='|' read -r name cmd expr <<<"${cases[$i]}"
  /usr/bin/python3 - "$name" "$tmp/$i.base" "$tmp/$i.new" <<'EOF'
import statistics, sys
name, fb, fn = sys.argv[1:4]
b = statistics.median(float(x) for x in open(fb))
n = statistics.median(float(x) for x in open(fn))
# Times (ms) and time ratios (x SIFT): base / new; rates (steps/s): new / base. Either way > 1 means NEW is faster.
speedup = b / n if "(ms)" in name or "SIFT)" in name else n / b
print(f"{name:40s} {b:10.2f} {n:10.2f} {speedup:8.2f}x")
EOF
done
