#!/usr/bin/env python3
"""Session 30: what --flow-window costs, as a ratio to extraction in the same process.

    PYTHONPATH=build/python models/s30/time_flow.py IMAGE [WINDOW]

Extracts IMAGE (fitted to 640x480) and a copy shifted by (3.4, -2.2) px with the shipped
model, matches, then times Extractor.refine_flow on the matches (median of 7 each)."""
import statistics
import sys
import time

import cv2
import numpy as np
import traqpoint


def median_ms(fn, n=7):
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(1000 * (time.perf_counter() - t))
    return statistics.median(times)


def main():
    img = cv2.cvtColor(cv2.resize(cv2.imread(sys.argv[1]), (640, 480)), cv2.COLOR_BGR2RGB)
    window = int(sys.argv[2]) if len(sys.argv) > 2 else 11
    shifted = cv2.warpAffine(img, np.float32([[1, 0, 3.4], [0, 1, -2.2]]), (640, 480),
                             flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    ex = traqpoint.Extractor(model="auto", max_keypoints=2048)
    f0, f1 = ex.extract(img), ex.extract(shifted)
    m = traqpoint.match(f0, f1)
    n = int((m["matches0"] >= 0).sum())
    extract = median_ms(lambda: ex.extract(shifted))
    flow = median_ms(lambda: ex.refine_flow(f0, f1, m, img, shifted, window=window))
    print(f"{n} matches; extract {extract:.1f} ms, refine_flow (window {window}) {flow:.2f} ms "
          f"= {flow / extract:.3f}x extraction")


if __name__ == "__main__":
    main()
