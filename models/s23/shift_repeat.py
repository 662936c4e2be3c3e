#!/usr/bin/env python3
"""Session 23: how far a detector's keypoints move when the image moves by whole pixels.

    PYTHONPATH=build/python /usr/bin/python3 models/s23/shift_repeat.py IMAGE MODEL [MODEL ...]

IMAGE is resized to 672 px wide (area). A 608 px wide crop starting at column 32 is the
reference; the crops starting at column 32 + s (s = 1, 2, 3, 4, 8) are the same picture moved
s px left. Each model's top-512 keypoints of the reference (those 40-560 px from its left
edge, so that they stay in every crop) are compared with the keypoints of each moved crop,
moved back: the share with a keypoint within 1 px / 2 px. "flip": the same for the whole
image against its mirror image (keypoints mirrored back). A MODEL is anything
traqpoint.Extractor takes: a model file, "sift", "orb"."""
import sys

import cv2
import numpy as np
import traqpoint as tq


def repeat(a, b, t):
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return float((d.min(1) < t).mean()) if len(a) and len(b) else 0.0


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    img = cv2.imread(sys.argv[1])
    if img is None:
        sys.exit(f"shift_repeat: cannot read {sys.argv[1]}")
    img = cv2.resize(img, (672, int(round(img.shape[0] * 672 / img.shape[1]))),
                     interpolation=cv2.INTER_AREA)
    rgb = np.ascontiguousarray(img[:, :, ::-1])
    tq.set_num_threads(1)
    shifts = (1, 2, 3, 4, 8)
    print("| model | " + " | ".join(f"shift {s} px: @1 / @2" for s in shifts) + " | flip: @1 / @2 |")
    print("|---|" + "---|" * (len(shifts) + 1))
    for model in sys.argv[2:]:
        ex = tq.Extractor(model=model, max_keypoints=512)
        ref = ex.extract(np.ascontiguousarray(rgb[:, 32:640]))["keypoints"]
        ref = ref[(ref[:, 0] > 40) & (ref[:, 0] < 560)]
        cells = []
        for s in shifts:
            k = ex.extract(np.ascontiguousarray(rgb[:, 32 + s:640 + s]))["keypoints"].copy()
            k[:, 0] += s
            cells.append(f"{100 * repeat(ref, k, 1):.0f} / {100 * repeat(ref, k, 2):.0f}")
        whole = ex.extract(rgb)["keypoints"]
        mirror = ex.extract(np.ascontiguousarray(rgb[:, ::-1]))["keypoints"].copy()
        mirror[:, 0] = rgb.shape[1] - 1 - mirror[:, 0]
        cells.append(f"{100 * repeat(whole, mirror, 1):.0f} / {100 * repeat(whole, mirror, 2):.0f}")
        print(f"| {model.split('/')[-1]} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
