#!/usr/bin/env python3
"""Session 27: why tracks end, on generated validation scenes with depth and poses.

Runs the VO tracker's association rule (eval/tracker.h: a track last seen at t-1 or t-2, keypoints
within --radius px of its last position, cosine > --cosine, mutual best) on every frame of each
scene, and classifies each step t-1 -> t of every track seen at t-1 with the ground truth (depth
and pose of frame t-1 carry its point into frame t):
  kept, correct   associated with a keypoint within --tol px of the true point
  kept, wrong     associated with another keypoint
  left view       the true point falls outside frame t
  occluded        frame t's depth there is nearer than the point by more than 5%
  beyond the gate the true point moved more than --radius px, out of the tracker's reach
  not detected    no keypoint of frame t within --tol px of the true point
  not associated  a keypoint is there, but the tracker did not take it (descriptor/gate)
Validation data only (never KITTI, ScanNet or graf).
  PYTHONPATH=build/python /usr/bin/python3 models/s27/track_ends.py SCENES_DIR \
      shipped=models/traqpoint-s.tqp sift [--max-keypoints 4096] [--nms-radius 2] > table.md
"""
import argparse
import glob
import json
import os

import numpy as np
import cv2
import traqpoint

OUTCOMES = ["kept, correct", "kept, wrong", "left view", "occluded", "beyond the gate",
            "not detected", "not associated"]


def load_scene(folder):
    meta = json.load(open(os.path.join(folder, "frames.json")))
    frames = []
    for f in meta["frames"]:
        frames.append({
            "image": os.path.join(folder, f["image"]),
            "depth": np.load(os.path.join(folder, f["depth"])).astype(np.float64),
            "K": np.array(f["K"], np.float64),
            "T": np.array(f["cam_from_world"], np.float64),
        })
    return frames


def carry(points, a, b):
    """Points [N,2] of frame a into frame b: xy [N,2], depth there [N], valid [N]."""
    h, w = a["depth"].shape
    u = np.clip(np.round(points[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(points[:, 1]).astype(int), 0, h - 1)
    z = a["depth"][v, u]
    valid = z > 0
    rays = np.linalg.solve(a["K"], np.stack([points[:, 0], points[:, 1], np.ones(len(points))]))
    cam_a = rays * z
    world = np.linalg.inv(a["T"]) @ np.vstack([cam_a, np.ones(len(points))])
    cam_b = (b["T"] @ world)[:3]
    zb = cam_b[2]
    valid &= zb > 1e-6
    proj = (b["K"] @ cam_b)[:2] / np.where(zb > 1e-6, zb, 1)
    return proj.T, zb, valid


def normalise(d):
    d = d.astype(np.float32)
    if d.dtype == np.uint8:
        d = np.unpackbits(d, axis=1).astype(np.float32) * 2 - 1
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def run(frames, extractor, radius, cosine, tol):
    feats = []
    for f in frames:
        img = cv2.cvtColor(cv2.imread(f["image"]), cv2.COLOR_BGR2RGB)
        x = extractor.extract(img)
        feats.append((x["keypoints"].astype(np.float64), normalise(x["descriptors"])))
    counts = dict.fromkeys(OUTCOMES, 0)
    # track state: last frame, last xy, last descriptor
    last_frame, last_xy, last_desc = [], [], []
    kp0, d0 = feats[0]
    for i in range(len(kp0)):
        last_frame.append(0); last_xy.append(kp0[i]); last_desc.append(d0[i])
    for t in range(1, len(frames)):
        kp, d = feats[t]
        cand = [k for k in range(len(last_frame)) if t - 1 - last_frame[k] <= 1]
        assoc = {}  # track -> keypoint
        if cand and len(kp):
            cxy = np.array([last_xy[k] for k in cand])
            cd = np.array([last_desc[k] for k in cand])
            dist = np.linalg.norm(cxy[:, None, :] - kp[None, :, :], axis=2)
            sim = cd @ d.T
            sim[dist > radius] = -np.inf
            best_k = sim.argmax(axis=1)
            best_t = sim.argmax(axis=0)
            for ci, k in enumerate(best_k):
                if np.isfinite(sim[ci, k]) and sim[ci, k] > cosine and best_t[k] == ci:
                    assoc[cand[ci]] = k
        # classify the steps of the tracks seen at t-1
        seen = [k for k in cand if last_frame[k] == t - 1]
        if seen:
            pts = np.array([last_xy[k] for k in seen])
            proj, zb, valid = carry(pts, frames[t - 1], frames[t])
            h, w = frames[t]["depth"].shape
            for j, k in enumerate(seen):
                p = proj[j]
                inside = valid[j] and 0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1
                if k in assoc:
                    ok = inside and np.linalg.norm(kp[assoc[k]] - p) <= tol
                    counts["kept, correct" if ok else "kept, wrong"] += 1
                    continue
                if not inside:
                    counts["left view"] += 1
                    continue
                zt = frames[t]["depth"][int(round(p[1])), int(round(p[0]))]
                if zt > 0 and zt < 0.95 * zb[j]:
                    counts["occluded"] += 1
                    continue
                if np.linalg.norm(p - last_xy[k]) > radius:
                    counts["beyond the gate"] += 1
                    continue
                near = len(kp) and np.min(np.linalg.norm(kp - p, axis=1)) <= tol
                counts["not associated" if near else "not detected"] += 1
        # update tracks
        taken = set(assoc.values())
        for k, i in assoc.items():
            last_frame[k] = t; last_xy[k] = kp[i]; last_desc[k] = d[i]
        for i in range(len(kp)):
            if i not in taken:
                last_frame.append(t); last_xy.append(kp[i]); last_desc.append(d[i])
    return counts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes")
    ap.add_argument("methods", nargs="+", help="NAME=MODEL or a baseline name")
    ap.add_argument("--max-keypoints", type=int, default=4096)
    ap.add_argument("--nms-radius", type=int, default=2, help="TraqPoint models' NMS radius")
    ap.add_argument("--radius", type=float, default=30.0)
    ap.add_argument("--cosine", type=float, default=0.5)
    ap.add_argument("--tol", type=float, default=3.0)
    a = ap.parse_args()
    scenes = sorted(glob.glob(os.path.join(a.scenes, "scene_*")))
    print(f"Steps t-1 -> t of the tracks seen at t-1, {len(scenes)} scenes of {a.scenes}, "
          f"tracker gate {a.radius:g} px, cosine > {a.cosine:g}, true point within {a.tol:g} px "
          f"(models/s27/track_ends.py). Percent of all steps.\n")
    print("| method | steps | " + " | ".join(OUTCOMES) + " | correct / (kept + not associated) |")
    print("|---|---:|" + "---:|" * (len(OUTCOMES) + 1))
    for spec in a.methods:
        name, model = (spec.split("=", 1) + [spec])[:2]
        ex = (traqpoint.Extractor(model=model, max_keypoints=a.max_keypoints,
                                  nms_radius=a.nms_radius) if "=" in spec else
              traqpoint.Extractor(model=model, max_keypoints=a.max_keypoints))
        total = dict.fromkeys(OUTCOMES, 0)
        for s in scenes:
            for k, v in run(load_scene(s), ex, a.radius, a.cosine, a.tol).items():
                total[k] += v
        n = sum(total.values())
        kept = total["kept, correct"] + total["kept, wrong"]
        share = total["kept, correct"] / max(kept + total["not associated"], 1)
        print(f"| {name} | {n} | " + " | ".join(f"{100 * total[o] / n:.1f}" for o in OUTCOMES)
              + f" | {100 * share:.1f} |", flush=True)


if __name__ == "__main__":
    main()
