#!/usr/bin/env bash
# Resection against a database COLMAP built (issue 15), the way a user would: the synthetic walk
# campus of bench/build_synth_colmap.sh (30 photos of one block, one phone's intrinsics) through
# COLMAP 3.8's feature_extractor, exhaustive_matcher and mapper (CPU); then
#   geolift: init, ingest gis (the campus map), ingest sfm of COLMAP's model (descriptors from its
#     database.db), align with ground-control points (each registered photo's centre in COLMAP's
#     frame against its surveyed position: the true centre), lift, and resection of the test
#     photos with and without the map's tests;
#   COLMAP: image_registrator of the same test photos into the same model and database (each
#     photo with its true intrinsics), its poses taken to the map by the similarity geolift align
#     found, so both go through one alignment.
# Scored on the exact poses at 0.25 m / 2 deg and 0.5 m / 5 deg (bench/score_resection.py).
# Usage: bench/run_resection_colmap_bench.sh [TEST_PHOTOS]   (default 12)
#   BENCH_WORK=DIR (default a new /tmp/geolift-resection-colmap.XXXXXX, kept)
#   BENCH_BUILD=DIR (default build): the build folder whose bin/ holds geolift and geolift-synth
set -euo pipefail
cd "$(dirname "$0")/.."
photos="${1:-12}"
build="${BENCH_BUILD:-$PWD/build}"  # a copy of build/ keeps the run safe from rebuilds
geolift="$build/bin/geolift"
score=(/usr/bin/python3 "$PWD/bench/score_resection.py")
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-resection-colmap.XXXXXX)}"
unset GEOLIFT_DB
export GEOLIFT_HOME="$work/home" QT_QPA_PLATFORM=offscreen
echo "work folder: $work" >&2
source bench/bench_lib.sh
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1 /proc/loadavg)"

# --- COLMAP builds the database and the model from the photos -------------------------------------
BENCH_WORK="$work/build" BENCH_TEST_PHOTOS="$photos" bench/build_synth_colmap.sh "$build"
scene="$work/build/scene"
colmap_dir="$work/build/colmap"
model="$colmap_dir/sparse/0"
[ -f "$model/images.txt" ] || { echo "COLMAP made no model 0" >&2; exit 1; }

# --- GCPs: the registered photos' centres, COLMAP frame against the map ---------------------------
/usr/bin/python3 - "$model/images.txt" "$scene/cameras" "$work/gcp.csv" <<'PY'
import json, os, sys
import numpy as np
images_txt, cameras, out = sys.argv[1:4]
def rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
truth = {}
for f in os.listdir(cameras):
    cam = json.load(open(os.path.join(cameras, f)))
    truth[cam["name"]] = -rot(cam["qvec"]).T @ np.array(cam["tvec"])
lines = [l for l in open(images_txt) if not l.startswith("#")]
rows = []
for header in lines[0::2]:
    f = header.split()
    if len(f) < 10 or f[9] not in truth:
        continue
    c = -rot([float(v) for v in f[1:5]]).T @ np.array([float(v) for v in f[5:8]])
    m = truth[f[9]]
    rows.append(f"{c[0]!r},{c[1]!r},{c[2]!r},{m[0]!r},{m[1]!r},{m[2]!r}")
with open(out, "w") as o:
    o.write("sfm_x,sfm_y,sfm_z,map_x,map_y,map_z\n" + "\n".join(rows) + "\n")
print(f"GCPs: {len(rows)} registered photos' centres", file=sys.stderr)
PY

# --- geolift ------------------------------------------------------------------------------------
rm -rf "$GEOLIFT_HOME"
"$geolift" -q init --crs EPSG:28992 >/dev/null
"$geolift" -q ingest gis "$scene/map.geojson" --label-field class --height-field height_m >/dev/null
"$geolift" -q ingest sfm "$model" --name colmap --database "$colmap_dir/database.db" >/dev/null
"$geolift" -q align colmap --gcp "$work/gcp.csv" --json > "$work/align.json"
/usr/bin/python3 -c "import json,sys; j=json.load(open(sys.argv[1])); print(f'alignment: {len(j[\"gcps\"])} GCPs, rms {j[\"rms_m\"]:.3f} m')" "$work/align.json"
"$geolift" -q images >/dev/null
"$geolift" -q lift >/dev/null
for mode in map map-no-guided no-gis; do
  flags=()
  [ "$mode" = no-gis ] && flags=(--no-gis)
  [ "$mode" = map-no-guided ] && flags=(--no-guided)
  "$geolift" -q resection "$scene/test_photos/images" --reconstruction colmap --retry \
    --camera "$scene/test_photos/ground_truth" --json "${flags[@]}" > "$work/geolift.$mode.json" || true
  echo "colmap-built geolift-$mode $("${score[@]}" "$scene" geolift "$work/geolift.$mode.json")"
done

# --- the same with the ground lifted flat from the map (the terrain the points give is checked
#     first: the median height of the lifted ground surfaces and their spread)
"$geolift" query sql "SELECT l.name, count(*) AS faces, round(percentile_cont(0.5) WITHIN GROUP (ORDER BY ST_ZMin(m.geom))::numeric, 2) AS median_zmin_m, round(min(ST_ZMin(m.geom))::numeric, 2) AS min_z_m, round(max(ST_ZMax(m.geom))::numeric, 2) AS max_z_m FROM geolift.meshes m JOIN geolift.features f ON f.id = m.feature_id JOIN geolift.labels l ON l.id = f.label_id WHERE l.name <> 'building' GROUP BY 1 ORDER BY 1" | sed 's/^/  ground lifted from the points: /'
"$geolift" lift --print-default-rules | /usr/bin/python3 -c '
import sys, yaml
rules = yaml.safe_load(sys.stdin)
for r in rules["rules"]:
    if r.get("lift") == "ground":
        r["surface"] = "flat"
        r["height"] = [{"attribute": "base_height_m", "unit": "m"}, {"default_m": 0.0}]
yaml.safe_dump(rules, sys.stdout, sort_keys=False)' > "$work/flat_ground.yaml"
"$geolift" -q lift --rules "$work/flat_ground.yaml" >/dev/null
for mode in map map-no-guided; do
  flags=()
  [ "$mode" = map-no-guided ] && flags=(--no-guided)
  "$geolift" -q resection "$scene/test_photos/images" --reconstruction colmap --retry \
    --camera "$scene/test_photos/ground_truth" --json "${flags[@]}" > "$work/geolift.flat.$mode.json" || true
  echo "colmap-built geolift-$mode-flat-ground $("${score[@]}" "$scene" geolift "$work/geolift.flat.$mode.json")"
done

# --- COLMAP's image_registrator on the same photos, model and database --------------------------
reg="$work/registrator"
colmap_register_test_photos "$colmap_dir/database.db" "$model" "$scene" "$reg"
read -r t0 t1 < "$reg/times"
per_photo=$(/usr/bin/python3 -c "print(($t1 - $t0) / $photos)")
echo "colmap-built colmap $("${score[@]}" "$scene" colmap "$reg/sparse_out/images.txt" "$work/align.json") colmap_seconds_per_photo=$per_photo"
