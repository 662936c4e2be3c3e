#!/usr/bin/python3
"""How the keypoints spread over a frame: every 10th frame of generated scenes, 4096 keypoints
per model; for each frame the share of the 32x32-px blocks holding at least one keypoint
(coverage), the share of the keypoints in the busiest 10% of the blocks, and the share of the
keypoints scoring above 0.5.
  /usr/bin/python3 models/s20/coverage.py SCENES MODEL [MODEL ...]
  e.g. SCENES = WORK/val/scenes/val640 of models/s20/validate.sh
Needs the traqpoint Python module (build/python) and python3-opencv.
"""
import glob
import os
import sys

import cv2
import numpy as np

root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(root, "build", "python"))
import traqpoint as tp  # noqa: E402

tp.set_num_threads(1)
frames = sorted(glob.glob(os.path.join(sys.argv[1], "scene_*", "images", "*.png")))[::10]
block = 32
for model in sys.argv[2:]:
    ex = tp.Extractor(model, max_keypoints=4096)
    cov, busy, scored = [], [], []
    for f in frames:
        img = cv2.cvtColor(cv2.imread(f), cv2.COLOR_BGR2RGB)
        r = ex.extract(img)
        k, s = np.asarray(r["keypoints"]), np.asarray(r["scores"])
        gh, gw = img.shape[0] // block, img.shape[1] // block
        g = np.zeros((gh, gw), int)
        np.add.at(g, (np.clip(k[:, 1] // block, 0, gh - 1).astype(int),
                      np.clip(k[:, 0] // block, 0, gw - 1).astype(int)), 1)
        cov.append((g > 0).mean())
        counts = np.sort(g.ravel())[::-1]
        busy.append(counts[: len(counts) // 10].sum() / max(1, g.sum()))
        scored.append(np.mean(s > 0.5))
    print(f"{model}: {len(frames)} frames | coverage {np.mean(cov):.3f} | busiest 10% of blocks "
          f"hold {np.mean(busy):.3f} | score > 0.5 {np.mean(scored):.3f}")
