#!/usr/bin/python3
"""Which part limits the shipped model on the aloe stereo pair (validation data): its own
keypoints, or other detectors' keypoints (SIFT, FAST, Shi-Tomasi from OpenCV) described by
its dense descriptor map (Extractor.describe_at) and matched by its dual-softmax matcher.
Prints the share of matches within 1 and 3 px, as `eval stereo --resize 640` counts them.
Needs the traqpoint module (build/python) and python3-opencv.
  /usr/bin/python3 models/s16/keypoint_swap.py ../shared/data/opencv_samples [MODEL]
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
f = 640 / max(left.shape[:2])
size = (round(left.shape[1] * f), round(left.shape[0] * f))
left = cv2.cvtColor(cv2.resize(left, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
right = cv2.cvtColor(cv2.resize(right, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
disp = cv2.resize(disp, size, interpolation=cv2.INTER_NEAREST) * (size[0] / disp.shape[1])
ex = tp.Extractor(model)


def precision(f0, f1, method="dual-softmax"):
    m = tp.match(f0, f1, method=method)["matches0"]
    i = np.where(m >= 0)[0]
    p0, p1 = f0["keypoints"][i], f1["keypoints"][m[i]]
    d = disp[np.round(p0[:, 1]).astype(int), np.round(p0[:, 0]).astype(int)]
    ok = d > 0
    e = np.hypot(p0[ok, 0] - d[ok] - p1[ok, 0], p0[ok, 1] - p1[ok, 1])
    return len(i), 100 * np.mean(e < 1), 100 * np.mean(e < 3)


def described(points_of):
    out = []
    for img in (left, right):
        k = np.ascontiguousarray(points_of(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)), np.float32)
        out.append({"keypoints": k, "descriptors": ex.describe_at(img, k)})
    return out


def fast(g):
    kp = sorted(cv2.FastFeatureDetector_create(20).detect(g), key=lambda k: -k.response)[:4096]
    return np.array([k.pt for k in kp])


def sift_points(g):
    return np.unique(np.array([k.pt for k in cv2.SIFT_create(4096).detect(g)]), axis=0)


def shi_tomasi(g):
    return cv2.goodFeaturesToTrack(g, 4096, 0.001, 3).reshape(-1, 2)


print("keypoints -> descriptor           matches  prec@1px  prec@3px")
rows = [("shipped model (its own)", precision(ex.extract(left), ex.extract(right)))]
for name, fn in [("SIFT", sift_points), ("FAST", fast), ("Shi-Tomasi", shi_tomasi)]:
    rows.append((name + " -> shipped dense map", precision(*described(fn))))
sift = tp.Extractor("sift")
rows.append(("SIFT -> SIFT (ratio test)", precision(sift.extract(left), sift.extract(right), "ratio")))
for name, (n, p1, p3) in rows:
    print(f"{name:32s} {n:8d}  {p1:8.1f}  {p3:8.1f}")
