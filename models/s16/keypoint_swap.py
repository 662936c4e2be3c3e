#!/usr/bin/python3
"""Which part limits the shipped model on the aloe stereo pair (validation data): its own
keypoints, or other detectors' keypoints (SIFT, FAST, Shi-Tomasi from OpenCV) described by
its dense descriptor map (Extractor.describe_at) and matched by its dual-softmax matcher.
Prints the share of matches within 1 and 3 px, as `eval stereo --resize 640` counts them.
Needs the traqpoint module (build/python) and python3-opencv.
  /usr/bin/python3 models/s16/keypoint_swap.py ../shared/data/opencv_samples [MODEL]
"""
import sys

import cv2
import numpy as np

from stereo_pair import load, match_errors, traqpoint as tp

samples = sys.argv[1]
model = sys.argv[2] if len(sys.argv) > 2 else "auto"
tp.set_num_threads(1)
left, right, disp = load(samples)
ex = tp.Extractor(model)


def precision(f0, f1, method="dual-softmax"):
    err, n = match_errors(f0, f1, disp, method)
    e = np.hypot(err[:, 0], err[:, 1])
    return n, 100 * np.mean(e < 1), 100 * np.mean(e < 3)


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
