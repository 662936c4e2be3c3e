#!/usr/bin/env bash
# Training-step speed of two traqpoint binaries with only the options every `bench train` has
# had (so an old commit's binary can be the base): stage 1 and stage 2 at 640x480 and at
# 320x240, 1 thread, BASE and NEW alternating ROUNDS times; medians and NEW/BASE printed.
#
#   scripts/bench-train-vs.sh BASE_BIN NEW_BIN [ROUNDS=3]
#
# Stage 1 uses bench train's default match count (10000, the reference's; about 4700 exist at
# 320x240), stage 2 train-mode BatchNorm (the only mode old binaries time).
set -euo pipefail
if [[ $# -lt 2 ]]; then
  sed -n '2,9p' "$0"
  exit 2
fi
base=$1 new=$2 rounds=${3:-3}
for b in "$base" "$new"; do
  [[ -x "$b" ]] || { echo "error: '$b' is not an executable" >&2; exit 2; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
sizes=("--height 480 --width 640 --iters 3 --warmup 1|640x480" "--iters 6 --warmup 2|320x240")
for ((r = 1; r <= rounds; ++r)); do
  for s in "${sizes[@]}"; do
    IFS='|' read -r args name <<<"$s"
    for which in base new; do
      bin=$base
      [[ $which == new ]] && bin=$new
      # shellcheck disable=SC2086
      out=$("$bin" bench train --threads 1 $args 2>&1 || true)
      s1=$(sed -n 's/^stage 1 ([^)]*): \([0-9.]*\) steps\/s.*/\1/p' <<<"$out" | head -1)
      s2=$(sed -n 's/^stage 2 ([^)]*): \([0-9.]*\) steps\/s.*/\1/p' <<<"$out" | head -1)
      [[ -n "$s1" && -n "$s2" ]] || { echo "error: no figures from $bin bench train $args" >&2; exit 1; }
      echo "$s1" >>"$tmp/stage-1 step $name.$which"
      echo "$s2" >>"$tmp/stage-2 step $name.$which"
    done
  done
  echo "round $r/$rounds done" >&2
done
printf '%-28s %12s %12s %9s\n' "steps/s (median of $rounds)" base new speed-up
for f in "$tmp"/*.base; do
  name=$(basename "$f" .base)
  /usr/bin/python3 - "$name" "$f" "$tmp/$name.new" <<'PY'
import statistics, sys
name, fb, fn = sys.argv[1:4]
b = statistics.median(float(x) for x in open(fb))
n = statistics.median(float(x) for x in open(fn))
print(f"{name:<28} {b:12.2f} {n:12.2f} {n / b:8.2f}x")
PY
done
