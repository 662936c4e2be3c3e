#!/usr/bin/python3
"""Where the keypoints of the aloe stereo pair (validation data) lie relative to the pixel
grid, per --subpixel mode and for SIFT: the share of keypoints with a fractional x, and a
histogram of the vertical error of the matches within 3 px (the pair is rectified, so the
true vertical offset is 0). Needs the traqpoint module (build/python) and python3-opencv.
  /usr/bin/python3 models/s16/subpixel_grid.py ../shared/data/opencv_samples [MODEL]
"""
import sys

import numpy as np

from stereo_pair import load, match_errors, traqpoint as tp

samples = sys.argv[1]
model = sys.argv[2] if len(sys.argv) > 2 else "auto"
tp.set_num_threads(1)
left, right, disp = load(samples)

bins = [0, 0.25, 0.5, 0.75, 1, 1.5, 2, 3]
print("method               fractional x (%)  matches<3px  |dy| histogram over", bins)
for name, ex in [("traqpoint softargmax", tp.Extractor(model)),
                 ("traqpoint parabola", tp.Extractor(model, subpixel="parabola")),
                 ("sift", tp.Extractor("sift"))]:
    f0, f1 = ex.extract(left), ex.extract(right)
    err, _ = match_errors(f0, f1, disp, ex.default_matcher)
    ey = err[:, 1]
    good = np.hypot(err[:, 0], err[:, 1]) < 3
    kx = f0["keypoints"][:, 0]
    frac = 100 * np.mean(np.abs(kx - np.round(kx)) > 0.05)
    hist = np.histogram(np.abs(ey[good]), bins=bins)[0]
    print(f"{name:20s} {frac:16.1f}  {good.sum():11d}  {hist.tolist()}")
