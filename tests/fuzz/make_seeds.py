#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (tests/fuzz/seeds/<target>/) from the project's test data:
examples/synthetic_campus (COLMAP text model, camera files, GCPs), examples/delft (LAS, cameras),
lift/default_rules.yaml and, when present, ../shared/data (OpenSfM's Berlin reconstruction,
dtcc's LAS). Each seed is cut down to a few records (libFuzzer mutates small inputs best) and kept
consistent, so that the fuzzer starts from inputs the parsers accept. The OpenMVG, Bundler, PLY and
label-map seeds are the campus subset rewritten in those formats. Run again after a format changes:
  python3 tests/fuzz/make_seeds.py [--shared-data DIR]
"""
import argparse
import json
import shutil
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SEEDS = ROOT / "tests" / "fuzz" / "seeds"
SEP = b"\n--geolift-fuzz-part--\n"  # tests/fuzz/fuzz_input.h kPartSeparator

COLMAP_MODELS = {"SIMPLE_PINHOLE": 0, "PINHOLE": 1, "SIMPLE_RADIAL": 2, "RADIAL": 3, "OPENCV": 4}


def data_lines(path):
    return [l for l in path.read_text().splitlines() if l.strip() and not l.startswith("#")]


def campus_subset(num_images=3, num_points=12):
    """A consistent COLMAP model: the first images, and points seen only by them."""
    sfm = ROOT / "examples" / "synthetic_campus" / "sfm"
    cams = {int(l.split()[0]): l.split() for l in data_lines(sfm / "cameras.txt")}
    img_lines = data_lines(sfm / "images.txt")
    images = []
    for i in range(0, len(img_lines), 2):
        head, pts = img_lines[i].split(), img_lines[i + 1].split()
        obs = [(float(pts[k]), float(pts[k + 1]), int(pts[k + 2])) for k in range(0, len(pts), 3)]
        images.append({"head": head, "obs": obs})
    images = images[:num_images]
    ids = {int(im["head"][0]) for im in images}
    points = []
    for l in data_lines(sfm / "points3D.txt"):
        f = l.split()
        track = [(int(f[k]), int(f[k + 1])) for k in range(8, len(f), 2)]
        if len(track) >= 2 and all(t[0] in ids for t in track):
            points.append({"id": int(f[0]), "xyz": [float(v) for v in f[1:4]],
                           "rgb": [int(v) for v in f[4:7]], "error": float(f[7]), "track": track})
        if len(points) == num_points:
            break
    kept = {p["id"] for p in points}
    for im in images:  # keep only the observations of kept points, re-indexed
        obs = [o for o in im["obs"] if o[2] in kept][:8]
        im["obs"] = obs
    index = {}
    for im in images:
        for k, o in enumerate(im["obs"]):
            index[(int(im["head"][0]), o[2])] = k
    for p in points:
        p["track"] = [(img, index[(img, p["id"])]) for img, _ in p["track"] if (img, p["id"]) in index]
    points = [p for p in points if len(p["track"]) >= 2]
    used_cams = {int(im["head"][8]) for im in images}
    cameras = [cams[c] for c in sorted(used_cams)]
    return cameras, images, points


def colmap_text(cameras, images, points):
    c = "".join(" ".join(f) + "\n" for f in cameras)
    i = ""
    for im in images:
        i += " ".join(im["head"]) + "\n"
        i += " ".join(f"{x} {y} {pid}" for x, y, pid in im["obs"]) + "\n"
    p = ""
    for pt in points:
        track = " ".join(f"{a} {b}" for a, b in pt["track"])
        p += f"{pt['id']} {' '.join(map(repr, pt['xyz']))} {' '.join(map(str, pt['rgb']))} {pt['error']} {track}\n"
    return c.encode(), i.encode(), p.encode()


def colmap_binary(cameras, images, points):
    c = struct.pack("<Q", len(cameras))
    for f in cameras:
        params = [float(v) for v in f[4:]]
        c += struct.pack("<iiQQ", int(f[0]), COLMAP_MODELS[f[1]], int(f[2]), int(f[3]))
        c += struct.pack(f"<{len(params)}d", *params)
    i = struct.pack("<Q", len(images))
    for im in images:
        h = im["head"]
        i += struct.pack("<i7di", int(h[0]), *[float(v) for v in h[1:8]], int(h[8]))
        i += h[9].encode() + b"\0" + struct.pack("<Q", len(im["obs"]))
        for x, y, pid in im["obs"]:
            i += struct.pack("<ddq", x, y, pid)
    p = struct.pack("<Q", len(points))
    for pt in points:
        p += struct.pack("<Q3d3BdQ", pt["id"], *pt["xyz"], *pt["rgb"], pt["error"], len(pt["track"]))
        for a, b in pt["track"]:
            p += struct.pack("<ii", a, b)
    return c, i, p


def quat_to_matrix(w, x, y, z):
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def transpose_times(r, t):
    return [sum(r[k][i] * t[k] for k in range(3)) for i in range(3)]


def openmvg(cameras, images, points):
    new = 0x80000000
    views, intrinsics, extrinsics, structure = [], [], [], []
    cam_index = {int(f[0]): k for k, f in enumerate(cameras)}
    for k, f in enumerate(cameras):
        p = [float(v) for v in f[4:]]
        focal, pp = (p[0], p[2:4]) if f[1] == "PINHOLE" else (p[0], p[1:3])
        data = {"width": int(f[2]), "height": int(f[3]), "focal_length": focal, "principal_point": pp}
        if f[1] == "SIMPLE_RADIAL":
            data["disto_k1"] = [p[3]]
            name = "pinhole_radial_k1"
        else:
            name = "pinhole"
        intrinsics.append({"key": k, "value": {"polymorphic_id": new | (k + 1), "polymorphic_name": name,
                                               "ptr_wrapper": {"id": new | (100 + k), "data": data}}})
    for k, im in enumerate(images):
        h = im["head"]
        w, x, y, z = map(float, h[1:5])
        r = quat_to_matrix(w, x, y, z)
        t = [float(v) for v in h[5:8]]
        centre = [-v for v in transpose_times(r, t)]
        views.append({"key": k, "value": {"polymorphic_id": 0x40000000, "ptr_wrapper": {
            "id": new | (200 + k), "data": {"local_path": "", "filename": h[9], "width": 1024,
                                             "height": 768, "id_view": k,
                                             "id_intrinsic": cam_index[int(h[8])], "id_pose": k}}}})
        extrinsics.append({"key": k, "value": {"rotation": r, "center": centre}})
    view_of = {int(im["head"][0]): k for k, im in enumerate(images)}
    for pt in points:
        obs = []
        for img, idx in pt["track"]:
            x, y, _ = images[view_of[img]]["obs"][idx]
            obs.append({"key": view_of[img], "value": {"id_feat": idx, "x": [x, y]}})
        structure.append({"key": pt["id"], "value": {"X": pt["xyz"], "observations": obs}})
    doc = {"sfm_data_version": "0.3", "root_path": "/data/images", "views": views,
           "intrinsics": intrinsics, "extrinsics": extrinsics, "structure": structure,
           "control_points": []}
    return json.dumps(doc, indent=1).encode()


def bundler(cameras, images, points):
    cams = {int(f[0]): f for f in cameras}
    out = f"# Bundle file v0.3\n{len(images)} {len(points)}\n"
    for im in images:
        h = im["head"]
        f = cams[int(h[8])]
        k1 = float(f[7]) if f[1] == "SIMPLE_RADIAL" else 0.0
        out += f"{float(f[4])} {k1} 0\n"
        r = quat_to_matrix(*map(float, h[1:5]))
        t = [float(v) for v in h[5:8]]
        flip = [1, -1, -1]
        for i in range(3):
            out += " ".join(repr(flip[i] * v) for v in r[i]) + "\n"
        out += " ".join(repr(flip[i] * t[i]) for i in range(3)) + "\n"
    view_of = {int(im["head"][0]): k for k, im in enumerate(images)}
    for pt in points:
        out += " ".join(map(repr, pt["xyz"])) + "\n" + " ".join(map(str, pt["rgb"])) + "\n"
        out += str(len(pt["track"]))
        for img, idx in pt["track"]:
            x, y, _ = images[view_of[img]]["obs"][idx]
            out += f" {view_of[img]} {idx} {x - 512} {384 - y}"
        out += "\n"
    listing = "".join(im["head"][9] + "\n" for im in images)
    return out.encode() + SEP + listing.encode()


def ply(points):
    header = ("ply\nformat {}\ncomment geolift fuzz seed\nelement vertex {}\n"
              "property double x\nproperty double y\nproperty double z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    seeds = {}
    body = "".join(f"{' '.join(map(repr, p['xyz']))} {' '.join(map(str, p['rgb']))}\n" for p in points)
    seeds["ascii.ply"] = (header.format("ascii 1.0", len(points)) + body + "3 0 1 2\n").encode()
    for order, fmt in (("<", "binary_little_endian 1.0"), (">", "binary_big_endian 1.0")):
        data = header.format(fmt, len(points)).encode()
        for p in points:
            data += struct.pack(order + "3d3B", *p["xyz"], *p["rgb"])
        data += struct.pack(order + "B3i", 3, 0, 1, 2)
        seeds[fmt.split()[0] + ".ply"] = data
    return seeds


def las_prefix(path, num_points):
    """The header, VLRs and first points of a LAS file, with the counts set to match."""
    data = bytearray(path.read_bytes())
    offset = struct.unpack_from("<I", data, 96)[0]
    record = struct.unpack_from("<H", data, 105)[0]
    minor = data[25]
    data = data[: offset + num_points * record]
    struct.pack_into("<I", data, 107, num_points)
    struct.pack_into("<5I", data, 111, num_points, 0, 0, 0, 0)
    if minor >= 4:
        struct.pack_into("<Q", data, 247, num_points)
        struct.pack_into("<Q", data, 255, num_points)
    return bytes(data)


def opensfm_subset(path, num_points):
    doc = json.loads(path.read_text())
    for rec in doc:
        rec["points"] = dict(list(rec.get("points", {}).items())[:num_points])
    return json.dumps(doc, indent=1).encode()


def write(target, name, data):
    (SEEDS / target).mkdir(parents=True, exist_ok=True)
    (SEEDS / target / name).write_bytes(data)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared-data", type=Path, default=ROOT.parent.parent / "shared" / "data")
    args = parser.parse_args()
    if SEEDS.exists():
        shutil.rmtree(SEEDS)
    cameras, images, points = campus_subset()
    write("colmap_text", "campus", SEP.join(colmap_text(cameras, images, points)))
    write("colmap_binary", "campus", SEP.join(colmap_binary(cameras, images, points)))
    write("openmvg", "campus.json", openmvg(cameras, images, points))
    write("bundler", "campus", bundler(cameras, images, points))
    for name, data in ply(points).items():
        write("ply", name, data)
    examples = ROOT / "examples"
    write("las", "delft_ahn3.las", las_prefix(examples / "delft" / "ahn3_thinned_2.las", 12))
    for name in ("img_0001.json", "img_0002.json"):
        write("camera_json", name, (examples / "synthetic_campus" / "cameras" / name).read_bytes())
    write("camera_json", "street_a.json", (examples / "delft" / "cameras" / "street_a.json").read_bytes())
    for name in ("gcp.csv", "gcp_2d.csv"):
        lines = (examples / "synthetic_campus" / name).read_text().splitlines(keepends=True)
        write("gcp_csv", name, "".join(lines[:7]).encode())
    write("gcp_csv", "gps.csv", b"name,lat,lon,alt\nimg_0001.jpg,52.0116,4.3571,12.5\n"
                                b"img_0002.jpg,52.0117,4.3573,12.7\n")
    write("rules_yaml", "default_rules.yaml", (ROOT / "lift" / "default_rules.yaml").read_bytes())
    write("label_map", "flat.yaml", b"lawn: plants\nerf: pavement\n")
    write("label_map", "structured.yaml",
          b"field: bgt_fysiekvoorkomen\nsynonyms: false\nlabels:\n  dirt: [139, 90, 43]\n"
          b"map:\n  Onverhard: dirt\n  erf: plants\n")
    shared = args.shared_data
    if (shared / "berlin_opensfm" / "reconstruction_example.json").exists():
        write("opensfm", "berlin.json",
              opensfm_subset(shared / "berlin_opensfm" / "reconstruction_example.json", 8))
    if (shared / "dtcc_minimal" / "pointcloud.las").exists():
        write("las", "dtcc_minimal.las", las_prefix(shared / "dtcc_minimal" / "pointcloud.las", 12))
    for target in sorted(p.name for p in SEEDS.iterdir()):
        files = sorted((SEEDS / target).iterdir())
        print(f"{target}: " + ", ".join(f"{f.name} ({f.stat().st_size} B)" for f in files))


if __name__ == "__main__":
    main()
