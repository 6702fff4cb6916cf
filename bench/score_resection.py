#!/usr/bin/env python3
"""Scores photo poses against the synthetic scene's exact ones (bench/run_resection_bench.sh).

  score_resection.py SCENE geolift REPORT.json     # geolift resection --json output (map frame)
  score_resection.py SCENE colmap IMAGES.txt [SIMILARITY.json]
                                                   # COLMAP text model (SfM frame: the scene's
                                                   # exact map_from_sfm is applied, or the
                                                   # scale/rotation/translation of the file)
Prints one JSON line: photos, posed, success at 0.25 m / 2 deg and at 0.5 m / 5 deg, median errors.
"""
import json
import math
import os
import sys

import numpy as np


def rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def truth(scene):
    out = {}
    folder = os.path.join(scene, "test_photos", "ground_truth")
    for f in sorted(os.listdir(folder)):
        cam = json.load(open(os.path.join(folder, f)))
        r = rot(cam["qvec"])
        out[cam["name"]] = (r, -r.T @ np.array(cam["tvec"]))
    return out


def geolift_poses(path):
    report = json.load(open(path))
    poses = {}
    for p in report["results"]:
        if p.get("status") == "posed":
            r = rot(p["qvec"])
            poses[p["photo"]] = (r, -r.T @ np.array(p["tvec"]))
    return poses, report.get("seconds_per_photo")


def colmap_poses(scene, images_txt, similarity=None):
    # The SfM frame to the map: the scene's exact one, or (a model COLMAP built, in a frame of its
    # own) the similarity geolift align found for it, which geolift's own poses also went through.
    gt = json.load(open(similarity or os.path.join(scene, "ground_truth.json")))
    s, r_ms, t_ms = gt["scale"], np.array(gt["rotation"]).reshape(3, 3), np.array(gt["translation"])
    poses = {}
    lines = [l for l in open(images_txt) if not l.startswith("#")]
    for header in lines[0::2]:
        f = header.split()
        if len(f) < 10:
            continue
        r_cs = rot([float(v) for v in f[1:5]])
        c_sfm = -r_cs.T @ np.array([float(v) for v in f[5:8]])
        # x_map = s R_ms x_sfm + t: the centre maps as a point, the rotation by R_ms.
        poses[f[9]] = (r_cs @ r_ms.T, s * r_ms @ c_sfm + t_ms)
    return poses


def main():
    scene, kind, path = sys.argv[1:4]
    similarity = sys.argv[4] if len(sys.argv) > 4 else None
    want = truth(scene)
    seconds = None
    if kind == "geolift":
        poses, seconds = geolift_poses(path)
    else:
        poses = colmap_poses(scene, path, similarity) if os.path.exists(path) else {}
    pos_err, ang_err = [], []
    ok25 = ok50 = 0
    for name, (r_true, c_true) in want.items():
        if name not in poses:
            continue
        r, c = poses[name]
        e = float(np.linalg.norm(c - c_true))
        a = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r.T @ r_true) - 1) / 2))))
        pos_err.append(e)
        ang_err.append(a)
        ok25 += e <= 0.25 and a <= 2
        ok50 += e <= 0.5 and a <= 5
    n = len(want)
    print(json.dumps({"photos": n, "posed": len(pos_err), "ok_0.25m_2deg": ok25 / n,
                      "ok_0.5m_5deg": ok50 / n,
                      "median_position_m": float(np.median(pos_err)) if pos_err else None,
                      "median_angle_deg": float(np.median(ang_err)) if ang_err else None,
                      "seconds_per_photo": seconds}))


if __name__ == "__main__":
    main()
