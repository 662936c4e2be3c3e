#!/bin/bash
# Session 27: the shipped file on the smooth 80-frame validation scenes with fewer and sparser
# keypoints (eval vo per scene, mean of the 4 scenes). From the repo root:
#   SCENES=WORK/smooth80/scenes/val640_smooth80 OUT=WORK/sparse models/s27/sparse.sh
set -e
bin=${BIN:-build/bin/traqpoint} sc=${SCENES:?SCENES: the val640_smooth80 scenes of slow_scenes.sh} out=${OUT:?OUT}
for cfg in "k1024:--max-keypoints 1024" "nms4:--nms-radius 4" "k1024nms4:--max-keypoints 1024 --nms-radius 4"; do
  name=${cfg%%:*} flags=${cfg#*:}
  for scene in $sc/scene_*; do
    d=$out/${name}_$(basename $scene)
    [ -f $d/summary.json ] || $bin eval vo --layout frames --frames $scene --methods shipped=models/traqpoint-s.tqp $flags --out $d --threads 1 --quiet > /dev/null
  done
  /usr/bin/python3 -c "
import glob,json
v=[json.load(open(f))['shipped'] for f in sorted(glob.glob('$out/${name}_scene_*/summary.json'))]
print('$name', 'AKTL %.2f'%(sum(x['aktl'] for x in v)/len(v)), 'kpts %.0f'%(sum(x['num_keypoints'] for x in v)/len(v)), 'ATE %.2f'%(sum(x['ate'] for x in v)/len(v)))" | tee -a $out/summary.txt
done
