#!/bin/bash
# Session 27: AKTL on validation scenes whose frames move within the tracker's gate.
# val640 (make-scenes seed 500, 4 scenes x 20 frames) moves the true point more than the
# tracker's 30 px in 48% of the steps (track_ends.py), because the generator jitters every
# frame's aim and roll independently by a few degrees. FRAMES=80 renders the same paths 4x
# denser (that jitter stays: it did not help); SMOOTH=1 renders them with --smooth-paths.
# Then `eval vo` per scene (AKTL, mean of the 4 scenes) and track_ends.py. Validation only.
#   OUT=/work/s27/slow RUNS=/work/s26/t6/runs models/s27/slow_scenes.sh          # 80 frames
#   OUT=/work/s27/smooth NAME=smooth FRAMES=20 SMOOTH=1 RUNS=... models/s27/slow_scenes.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${BIN:-$root/build/bin/traqpoint}"
out="${OUT:?OUT: output folder}" runs="${RUNS:?RUNS: the Table 6 runs folder}"
threads="${THREADS:-2}"
mkdir -p "$out"
slow="$out/scenes/val640_${NAME:-slow}"
smooth=()
[ "${SMOOTH:-0}" = 1 ] && smooth=(--smooth-paths)
[ -f "$slow/manifest.json" ] ||
  "$bin" make-scenes --out "$slow" --scenes 4 --frames "${FRAMES:-80}" --seed 500 --width 640 \
    --height 480 --trajectories orbit forward pan "${smooth[@]}" --quiet --threads "$threads"
shipped="$root/models/traqpoint-s.tqp"
methods="shipped=$shipped,no_rl_s0=$runs/no_rl_s0/model.tqp,full_s0=$runs/full_s0/model.tqp,sift,orb"
for scene in "$slow"/scene_*; do
  dir="$out/vo_$(basename "$scene")"
  [ -f "$dir/summary.json" ] ||
    "$bin" eval vo --layout frames --frames "$scene" --methods "$methods" --out "$dir" \
      --threads "$threads" --quiet > /dev/null
done
/usr/bin/python3 - "$out" <<'PY' | tee "$out/aktl_${NAME:-slow}.md"
import glob, json, sys
acc = {}
for f in sorted(glob.glob(f"{sys.argv[1]}/vo_scene_*/summary.json")):
    for m, row in json.load(open(f)).items():
        if isinstance(row, dict) and "aktl" in row:
            acc.setdefault(m, []).append((row["aktl"], row["ate"], row["mean_track_len"]))
print("| method | AKTL | ATE (m) | mean track length |\n|---|---:|---:|---:|")
for m, v in acc.items():
    n = len(v)
    print(f"| {m} | {sum(x[0] for x in v) / n:.2f} | {sum(x[1] for x in v) / n:.2f} | "
          f"{sum(x[2] for x in v) / n:.2f} |")
PY
PYTHONPATH="$root/build/python" /usr/bin/python3 "$root/models/s27/track_ends.py" "$slow" \
  "shipped=$shipped" "no_rl_s0=$runs/no_rl_s0/model.tqp" "full_s0=$runs/full_s0/model.tqp" \
  sift orb > "$out/track_ends_${NAME:-slow}.md"
cat "$out/track_ends_${NAME:-slow}.md"
