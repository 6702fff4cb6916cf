#!/usr/bin/env bash
# Command (1): installs what is missing, builds, and runs the main job on the bundled examples with
# geolift's embedded database ($GEOLIFT_HOME, default ~/.geolift). Safe to run again: every ingest
# replaces its earlier copy.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
geolift=build/bin/geolift
run() { echo "+ geolift $*" >&2; "$geolift" "$@"; }

# The project: Dutch RD New, where both example sites lie.
run init --crs EPSG:28992

# Delft: the BGT map (12 layers) and a thinned copy of its AHN3 lidar (RD New + NAP heights).
run ingest gis examples/delft/bgt/*.sqlite --replace
run ingest sfm examples/delft/ahn3_thinned_1.las --name ahn3_delft_1 --crs EPSG:7415 --replace
run ingest sfm examples/delft/ahn3_thinned_2.las --name ahn3_delft_2 --crs EPSG:7415 --replace

# The synthetic campus: its map and its SfM reconstruction (COLMAP, in its own frame).
run ingest gis examples/synthetic_campus/map.geojson --label-field class --height-field height_m --replace
run ingest sfm examples/synthetic_campus/sfm --name synthetic_campus --replace

# Alignment: the SfM model placed on the map from building corners clicked on the 2D map (no
# heights: the up direction comes from the cameras and the ground plane).
run align synthetic_campus --gcp examples/synthetic_campus/gcp_2d.csv
run images

# Lifting: every polygon becomes a 3D mesh by the default rules (geolift lift --print-default-rules):
# Delft's buildings and ground from its lidar, the campus from its height attributes and its aligned
# SfM points. Then the model goes out as CityJSON 2.0 and OBJ.
run lift
mkdir -p build/demo
run export cityjson build/demo/model.city.json
run export obj build/demo/model.obj

# Context: the model ray-cast into every posed camera (the campus's aligned SfM images and four
# street-level viewpoints placed in the Delft model): depth, normals, labels, feature ids, and a
# contact sheet per camera. Already rendered images are skipped on a second run.
for camera in examples/delft/cameras/*.json; do
  run image add "$camera" --replace
done
run context --all --out build/demo/context --contact-sheet --force

run info

# Questions asked of the model (geolift query; the SQL API behind it is in docs/schema.md).
run query image street_a.jpg --far-m 100
run query sql "SELECT label, count(*) AS features, round(sum(ST_Area(geom))) AS area_m2 FROM geolift.features_named GROUP BY 1 ORDER BY 2 DESC"
# Serving: geolift serve answers over HTTP on loopback (OGC API - Features, context maps rendered
# from the model in memory, POST /render). Started here on a free port for one question, then stopped.
serve_log=$(mktemp)
trap 'rm -f "$serve_log"' EXIT
echo "+ geolift serve --port 0" >&2
"$geolift" serve --port 0 >"$serve_log" 2>&1 &
serve_pid=$!
for _ in $(seq 100); do grep -q "listening on" "$serve_log" && break; sleep 0.1; done
url=$(sed -n 's/^geolift serve: listening on \(http[^ ]*\) .*/\1/p' "$serve_log")
if [ -z "$url" ]; then
  cat "$serve_log" >&2
  kill "$serve_pid" 2>/dev/null || true
  exit 1
fi
echo "+ curl '${url}images/street_a.jpg/features'" >&2
curl -sf "${url}images/street_a.jpg/features" | python3 -c '
import json, sys
features = json.load(sys.stdin)["features"]
print("street_a.jpg sees %d features; the largest:" % len(features))
for f in features[:3]:
    print("  %-10s feature %d: %.1f%% of the image, nearest %.1f m"
          % (f["label"], f["feature_id"], 100 * f["share"], f["nearest_depth_m"]))'
kill -TERM "$serve_pid"
wait "$serve_pid" || true

echo >&2
echo "Serve the model: $geolift serve   (listens on http://127.0.0.1:8080/; --port, --host)" >&2
echo "  then e.g.: curl 'http://127.0.0.1:8080/surface?x=85052&y=447540'" >&2
echo "The lifted model: build/demo/model.city.json (CityJSON 2.0) and build/demo/model.obj" >&2
echo "Context per camera: build/demo/context/NAME/ (open contact_sheet.png)" >&2
echo "The project database: psql \"\$($geolift db url)\"" >&2
