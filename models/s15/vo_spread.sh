#!/bin/bash
# Session 15: how much the KITTI 00 100-119 `eval vo` figures of a TraqPoint model move when
# the keypoint budget moves by a few percent (3800 / 4000 / 4096 / 4300), for the session-7
# file, the shipped file without and with --refine-radius 2, and SIFT. A check of how far
# one 20-frame sequence can be trusted; nothing is chosen on it.
#   WORK=/work/s15/vo_spread SHARED=../shared/data models/s15/vo_spread.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mkdir -p "${WORK:-/work/s15/vo_spread}" && cd "${WORK:-/work/s15/vo_spread}" && pwd)"
shared="$(cd "${SHARED:-$root/../shared/data}" && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
k="$shared/kitti_00_100-119"
old="$work/s7_shipped.tqp"
[ -f "$old" ] || git -C "$root" show 9029fc3:models/traqpoint-s.tqp > "$old"
new="$root/models/traqpoint-s.tqp"
echo "| keypoints | method | R | ATE (m) | MTE (m) | rotation error (deg) | AKTL |"
echo "|---|---|---|---|---|---|---|"
for n in 3800 4000 4096 4300; do
  for r in 0 2; do
    m="shipped=$new"
    [ "$r" = 0 ] && m="$m,s7=$old,sift"
    o="$work/k${n}_r$r"
    [ -f "$o/summary.json" ] || "$bin" eval vo --layout kitti --images "$k/images" \
      --poses "$k/KITTI_00_gt.txt" --fx 718.856 --fy 718.856 --cx 607.1928 --cy 185.2157 \
      --methods "$m" --max-keypoints "$n" --refine-radius "$r" --out "$o" --threads 2 --quiet \
      > "$o.log"
    /usr/bin/python3 -c "
import json, sys
s = json.load(open(sys.argv[1]))
for name in sorted(s):
    v = s[name]
    print(f'| {sys.argv[2]} | {name} | {sys.argv[3]} | {v[\"ate\"]:.2f} | {v[\"mte\"]:.2f} | {v[\"rot_err\"]:.2f} | {v[\"aktl\"]:.2f} |')
" "$o/summary.json" "$n" "$r"
  done
done
