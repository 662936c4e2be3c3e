"""The aloe stereo pair of ../shared/data/opencv_samples as `eval stereo --resize 640` prepares
it (one scale, area interpolation, disparities scaled with x), shared by subpixel_grid.py and
keypoint_swap.py. Imports the traqpoint module from build/python."""
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "build", "python"))
import traqpoint  # noqa: E402,F401  (re-exported for the scripts)


def load(samples, long_side=640):
    """Returns (left RGB, right RGB, disparity float32) at `long_side` px."""
    left = cv2.imread(os.path.join(samples, "aloeL.jpg"))
    right = cv2.imread(os.path.join(samples, "aloeR.jpg"))
    disp = cv2.imread(os.path.join(samples, "aloeGT.png"), cv2.IMREAD_UNCHANGED)
    if left is None or right is None or disp is None:
        sys.exit(f"cannot read aloeL.jpg, aloeR.jpg and aloeGT.png from {samples}")
    f = long_side / max(left.shape[:2])
    size = (round(left.shape[1] * f), round(left.shape[0] * f))
    to_rgb = lambda im: cv2.cvtColor(cv2.resize(im, size, interpolation=cv2.INTER_AREA),
                                     cv2.COLOR_BGR2RGB)
    disp = cv2.resize(disp.astype(np.float32), size, interpolation=cv2.INTER_NEAREST)
    return to_rgb(left), to_rgb(right), disp * (size[0] / left.shape[1])


def match_errors(f0, f1, disp, method):
    """Matches f0 -> f1 with traqpoint.match and returns the (dx, dy) errors [M,2] of the matches
    whose left point has a ground-truth disparity, and the number of matches."""
    m = traqpoint.match(f0, f1, method=method)["matches0"]
    i = np.where(m >= 0)[0]
    p0, p1 = f0["keypoints"][i], f1["keypoints"][m[i]]
    d = disp[np.round(p0[:, 1]).astype(int), np.round(p0[:, 0]).astype(int)]
    ok = d > 0
    return np.stack([p0[ok, 0] - d[ok] - p1[ok, 0], p0[ok, 1] - p1[ok, 1]], 1), len(i)
