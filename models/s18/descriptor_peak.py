#!/usr/bin/python3
"""How sharply a model's dense descriptor peaks at the true point, on the demo's pairs.
Runs `traqpoint demo --save-pairs` into OUT (once), then for each pair:
  - the shipped matcher's wrong matches (>= 3 px under the true H): their error histogram and
    the share that had a keypoint within 3 px of the true point in image 1;
  - for every keypoint of image 0 that lands inside image 1, the cosine of its descriptor with
    image 1's dense map at the true point, minus the mean over 8 points r px around it, and
    "peak": the share of keypoints where the true point beats all 8 (r = 1, 2, 3, 4, 6, 8).
Needs the traqpoint Python module (build/python) and python3-opencv.
  /usr/bin/python3 models/s18/descriptor_peak.py OUT [MODEL ...]
"""
import os
import subprocess
import sys

import numpy as np
import cv2

root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(root, "build", "python"))
import traqpoint as tp  # noqa: E402

out = sys.argv[1]
models = sys.argv[2:] or ["auto"]
if not os.path.exists(os.path.join(out, "summary.json")):
    subprocess.run([os.path.join(root, "build", "bin", "traqpoint"), "demo", "--out", out,
                    "--save-pairs", "--threads", "1", "--quiet"], check=True)
pairs = sorted(f[:-6] for f in os.listdir(out) if f.endswith("_H.txt"))
tp.set_num_threads(1)


def rgb(path):
    return cv2.cvtColor(cv2.imread(path), cv2.COLOR_BGR2RGB)


def warp(H, k):
    q = np.c_[k, np.ones(len(k))] @ H.T
    return (q[:, :2] / q[:, 2:]).astype(np.float32)


for model in models:
    ex = tp.Extractor(model, max_keypoints=2048)
    print(f"model {model}")
    for name in pairs:
        i0, i1 = rgb(f"{out}/{name}_0.png"), rgb(f"{out}/{name}_1.png")
        H = np.loadtxt(f"{out}/{name}_H.txt")
        f0, f1 = ex.extract(i0), ex.extract(i1)
        m0 = np.asarray(tp.match(f0, f1)["matches0"])
        idx = np.where(m0 >= 0)[0]
        truth = warp(H, f0["keypoints"][idx])
        err = np.hypot(*(truth - f1["keypoints"][m0[idx]]).T)
        wrong = err >= 3
        near = np.min(np.hypot(*(f1["keypoints"][None] - truth[:, None]).transpose(2, 0, 1)), 1)
        hist = np.histogram(np.minimum(err, 1e3), [0, 1, 2, 3, 5, 8, 12, 20, 50, 1e3])[0]
        print(f"  {name}: {len(err)} matches, inlier ratio {np.mean(~wrong):.3f}; error "
              f"histogram 0/1/2/3/5/8/12/20/50 px: {' '.join(map(str, hist))}; wrong ones with a "
              f"keypoint within 3 px of the truth: {np.mean(near[wrong] < 3):.2f}")
        q = warp(H, f0["keypoints"])
        h, w = i1.shape[:2]
        inside = (q[:, 0] > 8) & (q[:, 1] > 8) & (q[:, 0] < w - 9) & (q[:, 1] < h - 9)
        q, d0 = q[inside], f0["descriptors"][inside]
        c0 = np.sum(d0 * ex.describe_at(i1, np.ascontiguousarray(q)), 1)
        row = []
        for r in (1, 2, 3, 4, 6, 8):
            around = []
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                p = np.ascontiguousarray(q + np.float32([r * np.cos(a), r * np.sin(a)]))
                around.append(np.sum(d0 * ex.describe_at(i1, p), 1))
            around = np.array(around)
            row.append(f"r={r}: drop {np.mean(c0 - around.mean(0)):.3f} peak "
                       f"{np.mean(c0 > around.max(0)):.2f}")
        print(f"    cos at truth {np.mean(c0):.3f}; " + "; ".join(row))
