#!/usr/bin/python3
"""Where the keypoints of the aloe stereo pair (validation data) lie relative to the pixel
grid, per --subpixel mode and for SIFT: the share of keypoints with a fractional x, and a
histogram of the vertical error of the matches within 3 px (the pair is rectified, so the
true vertical offset is 0). Needs the traqpoint module (build/python) and python3-opencv.
  /usr/bin/python3 models/s16/subpixel_grid.py ../shared/data/opencv_samples [MODEL]
"""
import os
import sys

import cv2
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "build", "python"))
import traqpoint as tp  # noqa: E402

samples = sys.argv[1]
model = sys.argv[2] if len(sys.argv) > 2 else "auto"
tp.set_num_threads(1)
left = cv2.imread(os.path.join(samples, "aloeL.jpg"))
right = cv2.imread(os.path.join(samples, "aloeR.jpg"))
disp = cv2.imread(os.path.join(samples, "aloeGT.png"), cv2.IMREAD_UNCHANGED).astype(np.float32)
# As `eval stereo --resize 640`: one scale, area interpolation, disparities scaled with x.
f = 640 / max(left.shape[:2])
size = (round(left.shape[1] * f), round(left.shape[0] * f))
left = cv2.cvtColor(cv2.resize(left, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
right = cv2.cvtColor(cv2.resize(right, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
disp = cv2.resize(disp, size, interpolation=cv2.INTER_NEAREST) * (size[0] / disp.shape[1])

bins = [0, 0.25, 0.5, 0.75, 1, 1.5, 2, 3]
print("method               fractional x (%)  matches<3px  |dy| histogram over", bins)
for name, ex in [("traqpoint softargmax", tp.Extractor(model)),
                 ("traqpoint parabola", tp.Extractor(model, subpixel="parabola")),
                 ("sift", tp.Extractor("sift"))]:
    f0, f1 = ex.extract(left), ex.extract(right)
    m = tp.match(f0, f1, method=ex.default_matcher)["matches0"]
    i = np.where(m >= 0)[0]
    p0, p1 = f0["keypoints"][i], f1["keypoints"][m[i]]
    d = disp[np.round(p0[:, 1]).astype(int), np.round(p0[:, 0]).astype(int)]
    ok = d > 0
    ex_, ey = p0[ok, 0] - d[ok] - p1[ok, 0], p0[ok, 1] - p1[ok, 1]
    good = np.hypot(ex_, ey) < 3
    kx = f0["keypoints"][:, 0]
    frac = 100 * np.mean(np.abs(kx - np.round(kx)) > 0.05)
    hist = np.histogram(np.abs(ey[good]), bins=bins)[0]
    print(f"{name:20s} {frac:16.1f}  {good.sum():11d}  {hist.tolist()}")
