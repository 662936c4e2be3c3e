#!/usr/bin/env python3
"""Writes the pairs-with-GT text file of the slambook2 ch5 RGB-D frames (validation data).

The 5 Kinect frames `color/1..5.png` come with camera-to-world poses `pose.txt` (one line per
frame: tx ty tz qx qy qz qw) and the intrinsics of slambook2's joinMap.cpp (fx 518, fy 519,
cx 325.5, cy 253.5). Every pair (i < j) becomes one line of the format `traqpoint eval pose
--layout text` reads: name0 name1 rot0 rot1 K0(9) K1(9) T_0to1(16), T_0to1 mapping camera-i
points to camera j.

    python3 scripts/rgbd-pose-pairs.py ../shared/data/slambook2_rgbd/ch5/rgbd > pairs.txt
    traqpoint eval pose --pairs pairs.txt --images ../shared/data/slambook2_rgbd/ch5/rgbd/color \
        --methods auto,sift,orb --out out/slambook2
"""
import sys

import numpy as np


def rotation(qx, qy, qz, qw):
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    world_from_cam = []
    with open(f"{root}/pose.txt") as f:
        for line in f:
            v = [float(t) for t in line.split()]
            if len(v) != 7:
                continue
            T = np.eye(4)
            T[:3, :3] = rotation(*v[3:])
            T[:3, 3] = v[:3]
            world_from_cam.append(T)
    K = np.array([[518.0, 0, 325.5], [0, 519.0, 253.5], [0, 0, 1]])
    fmt = lambda a: " ".join(f"{x:.9g}" for x in a.reshape(-1))
    for i in range(len(world_from_cam)):
        for j in range(i + 1, len(world_from_cam)):
            T_0to1 = np.linalg.inv(world_from_cam[j]) @ world_from_cam[i]
            print(f"{i + 1}.png {j + 1}.png 0 0 {fmt(K)} {fmt(K)} {fmt(T_0to1)}")


if __name__ == "__main__":
    main()
