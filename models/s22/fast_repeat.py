#!/usr/bin/env python3
"""Session 22: how often cv::FAST itself, the warm-up's teacher, finds a left keypoint again in
the right image of the aloe pair, with `eval stereo`'s definitions (docs/eval.md): both images
and the disparity map at 640 px, the disparity at the left keypoint's nearest pixel, a right
keypoint within 1 / 3 px of (x - d, y). FAST as the warm-up runs it (threshold 20, non-max
suppression), on grey images, strongest 4096 corners (`eval stereo`'s keypoint budget).

    /usr/bin/python3 models/s22/fast_repeat.py ../shared/data/opencv_samples
"""
import pathlib
import sys

import cv2
import numpy as np


def main():
    d = pathlib.Path(sys.argv[1])
    left, right = (cv2.imread(str(d / n), cv2.IMREAD_GRAYSCALE) for n in ("aloeL.jpg", "aloeR.jpg"))
    disp = cv2.imread(str(d / "aloeGT.png"), cv2.IMREAD_UNCHANGED).astype(np.float32)
    f = 640.0 / max(left.shape)
    size = (round(left.shape[1] * f), round(left.shape[0] * f))
    left, right = (cv2.resize(im, size, interpolation=cv2.INTER_AREA) for im in (left, right))
    disp = cv2.resize(disp, size, interpolation=cv2.INTER_NEAREST) * (size[0] / disp.shape[1])
    fast = cv2.FastFeatureDetector_create(threshold=20, nonmaxSuppression=True)

    def corners(im):
        kps = sorted(fast.detect(im), key=lambda k: -k.response)[:4096]
        return np.float32([k.pt for k in kps])

    k0, k1 = corners(left), corners(right)
    x = np.clip(np.rint(k0[:, 0]).astype(int), 0, size[0] - 1)
    y = np.clip(np.rint(k0[:, 1]).astype(int), 0, size[1] - 1)
    d0 = disp[y, x]
    has = d0 > 0
    truth = np.stack([k0[:, 0] - d0, k0[:, 1]], 1)[has]
    nearest = np.sqrt(((truth[:, None, :] - k1[None, :, :]) ** 2).sum(-1)).min(1)
    print(f"FAST (threshold 20, NMS, top 4096) on aloe at 640 px: {len(k0)} / {len(k1)} corners, "
          f"repeat@1px {100 * np.mean(nearest < 1):.1f}%, repeat@3px {100 * np.mean(nearest < 3):.1f}%")


if __name__ == "__main__":
    main()
