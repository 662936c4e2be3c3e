#!/usr/bin/python3
"""Detector repeatability on the demo's warped photo pairs, at 1 / 1.5 / 3 px.
Runs `traqpoint demo --save-pairs` into OUT (once), then for each model and pair: the share of
image-0 keypoints landing inside image 1 (under the true H) that have an image-1 keypoint
within 1, 1.5 and 3 px; of the matches, the share within 3 px (the demo's inlier ratio), their
mean error (each capped at 100 px, as the demo does) and the share of the correct ones within
1 px. "fast" is cv::FAST (threshold 10, NMS, strongest 2048), detector only; "sift" is OpenCV
SIFT with its ratio-test matcher.
  /usr/bin/python3 models/s19/repeatability.py OUT [MODEL ...]   (default: auto sift fast)
Needs the traqpoint Python module (build/python) and python3-opencv.
"""
import os
import subprocess
import sys

import cv2
import numpy as np

root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(root, "build", "python"))
import traqpoint as tp  # noqa: E402

out = sys.argv[1]
models = sys.argv[2:] or ["auto", "sift", "fast"]
if not os.path.exists(os.path.join(out, "summary.json")):
    subprocess.run([os.path.join(root, "build", "bin", "traqpoint"), "demo", "--out", out,
                    "--save-pairs", "--threads", "1", "--quiet"], check=True)
pairs = sorted(f[:-6] for f in os.listdir(out) if f.endswith("_H.txt"))
tp.set_num_threads(1)


def warp(H, k):
    q = np.c_[k, np.ones(len(k))] @ H.T
    return (q[:, :2] / q[:, 2:]).astype(np.float32)


def nearest(a, b):
    return np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1)).min(1) if len(b) else np.full(len(a), np.inf)


def fast(gray):
    kps = sorted(cv2.FastFeatureDetector_create(10, True).detect(gray), key=lambda p: -p.response)
    return np.array([p.pt for p in kps[:2048]], np.float32).reshape(-1, 2)


print("model pair: keypoints | repeatability @1 / @1.5 / @3 px | matches, inlier ratio, "
      "mean error px, correct ones within 1 px")
for model in models:
    ex = None if model == "fast" else tp.Extractor(model, max_keypoints=2048)
    for name in pairs:
        img = [cv2.imread(f"{out}/{name}_{i}.png") for i in (0, 1)]
        H = np.loadtxt(f"{out}/{name}_H.txt")
        if ex is None:
            k0, k1 = (fast(cv2.cvtColor(i, cv2.COLOR_BGR2GRAY)) for i in img)
        else:
            f0, f1 = (ex.extract(cv2.cvtColor(i, cv2.COLOR_BGR2RGB)) for i in img)
            k0, k1 = f0["keypoints"], f1["keypoints"]
        q = warp(H, k0)
        h, w = img[1].shape[:2]
        inside = (q[:, 0] > 4) & (q[:, 1] > 4) & (q[:, 0] < w - 5) & (q[:, 1] < h - 5)
        d = nearest(q[inside], k1)
        line = (f"{model} {name}: {len(k0)} | {np.mean(d < 1):.3f} / {np.mean(d < 1.5):.3f} / "
                f"{np.mean(d < 3):.3f}")
        if ex is not None:
            m0 = np.asarray(tp.match(f0, f1, method=ex.default_matcher)["matches0"])
            idx = np.where(m0 >= 0)[0]
            err = np.hypot(*(warp(H, k0[idx]) - k1[m0[idx]]).T)
            ok = err < 3
            line += (f" | {len(err)}, {np.mean(ok):.3f}, {np.minimum(err, 100).mean():.2f}, "
                     f"{np.mean(err[ok] < 1):.2f}")
        print(line, flush=True)
