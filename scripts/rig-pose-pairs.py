#!/usr/bin/env python3
"""Real posed pairs from the opencv_samples chessboard stereo rig (validation data).

The 13 left/right pairs (left01..left14, right01..right14, no 10; 640x480 gray, one fixed
rig) come without extrinsics, and the intrinsics in intrinsics.yml do not fit the left camera
(solvePnP on its chessboards leaves 1.3-2.9 px RMS). So this script calibrates the rig again
from the 9x6 inner chessboard corners (cv2.stereoCalibrate with OpenCV's stereo_calib sample
flags: same focal length, aspect 1, no tangential distortion, k1 and k2 only), undistorts every
image with its camera's result (the intrinsic matrix is kept), and writes the pairs-with-GT
text file of `traqpoint eval pose --layout text`: name0 name1 rot0 rot1 K0(9) K1(9)
T_0to1(16), T_0to1 mapping left-camera points to the right camera (translation in
chessboard squares; the pose benchmark uses its direction only).

The ground truth is the same rig pose for all 13 pairs; the scene behind the moving
chessboard is one office. What varies is where the board is, so the pairs test how well a
method's matches pin down one small real baseline (about 3.3 squares, 1 degree of rotation)
on a real sensor: noise, blur, low texture and a repeated pattern.

    /usr/bin/python3 scripts/rig-pose-pairs.py ../shared/data/opencv_samples OUT
    traqpoint eval pose --pairs OUT/pairs.txt --images OUT/images --methods auto,sift,orb ...

It prints the calibration's RMS reprojection error (px) and refuses a calibration above 1 px.
"""
import os
import sys

import cv2
import numpy as np

PAIRS = [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14]
BOARD = (9, 6)  # inner corners


def corners(path):
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        sys.exit(f"rig-pose-pairs: cannot read {path}")
    found, pts = cv2.findChessboardCorners(img, BOARD)
    if not found:
        sys.exit(f"rig-pose-pairs: no {BOARD[0]}x{BOARD[1]} chessboard found in {path}")
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    return img, cv2.cornerSubPix(img, pts, (11, 11), (-1, -1), crit)


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: rig-pose-pairs.py OPENCV_SAMPLES_DIR OUT_DIR")
    src, out = sys.argv[1], sys.argv[2]
    intr = os.path.join(src, "intrinsics.yml")
    fs = cv2.FileStorage(intr, cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        sys.exit(f"rig-pose-pairs: cannot read {intr}")
    m1, d1, m2, d2 = (fs.getNode(k).mat() for k in ("M1", "D1", "M2", "D2"))
    board = np.zeros((BOARD[0] * BOARD[1], 3), np.float32)
    board[:, :2] = np.mgrid[0:BOARD[0], 0:BOARD[1]].T.reshape(-1, 2)
    images, left, right = [], [], []
    for i in PAIRS:
        li, lc = corners(os.path.join(src, f"left{i:02d}.jpg"))
        ri, rc = corners(os.path.join(src, f"right{i:02d}.jpg"))
        images.append((i, li, ri))
        left.append(lc)
        right.append(rc)
    h, w = images[0][1].shape
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_ASPECT_RATIO |
             cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_SAME_FOCAL_LENGTH | cv2.CALIB_FIX_K3)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5)
    rms, k1, dist1, k2, dist2, rot, t, _, _ = cv2.stereoCalibrate(
        [board] * len(PAIRS), left, right, m1.copy(), d1.copy(), m2.copy(), d2.copy(), (w, h),
        flags=flags, criteria=crit)
    angle = np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1)))
    print(f"rig-pose-pairs: stereo calibration RMS {rms:.3f} px, baseline "
          f"{np.linalg.norm(t):.3f} squares, rotation {angle:.2f} deg", file=sys.stderr)
    if rms > 1.0:
        sys.exit(f"rig-pose-pairs: calibration RMS {rms:.2f} px is too high to serve as ground truth")
    os.makedirs(os.path.join(out, "images"), exist_ok=True)
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = t.ravel()
    lines = []
    for i, li, ri in images:
        names = (f"left{i:02d}.png", f"right{i:02d}.png")
        for name, img, k, d in ((names[0], li, k1, dist1), (names[1], ri, k2, dist2)):
            path = os.path.join(out, "images", name)
            tmp = path + ".tmp.png"
            cv2.imwrite(tmp, cv2.undistort(img, k, d))
            os.replace(tmp, path)
        vals = [*names, "0", "0", *(f"{v:.9g}" for v in k1.ravel()),
                *(f"{v:.9g}" for v in k2.ravel()), *(f"{v:.9g}" for v in pose.ravel())]
        lines.append(" ".join(vals))
    tmp = os.path.join(out, "pairs.txt.tmp")
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, os.path.join(out, "pairs.txt"))


if __name__ == "__main__":
    main()
