#!/usr/bin/env bash
# Delft acceptance (issue 4): geolift's lift of the BGT map + AHN3 lidar against 3dfier's model of
# exactly that input (reference_3dfier/testarea.json), on the same measure, side by side:
# per building the median |roof - class 6 points| in its footprint, per ground polygon the same
# against class 2/9 points, open solids and cracks.
#   bench/run_delft_accuracy.sh [BUILD_DIR]      (default build; data in ../shared/data/delft)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
geolift=$build/bin/geolift
metrics=$build/bin/geolift-bench-delft-metrics
data=${GEOLIFT_SHARED_DATA:-$(cd .. && pwd)/shared/data}/delft
work=$(mktemp -d /tmp/geolift-delft-accuracy.XXXXXX)
export GEOLIFT_HOME=$work/home
trap '"$geolift" -q db stop >/dev/null 2>&1 || true' EXIT
"$geolift" -q init --crs EPSG:28992
"$geolift" -q ingest gis "$data"/bgt_sqlite/*.sqlite
"$geolift" -q ingest sfm "$data/ahn3_las/ahn3_cropped_1.las" --name ahn3_1 --crs EPSG:7415
"$geolift" -q ingest sfm "$data/ahn3_las/ahn3_cropped_2.las" --name ahn3_2 --crs EPSG:7415
"$geolift" lift | sed -n '1,5p'
"$geolift" -q export cityjson "$work/geolift.city.json"
las=("$data/ahn3_las/ahn3_cropped_1.las" "$data/ahn3_las/ahn3_cropped_2.las")
echo "== geolift"
"$metrics" "$work/geolift.city.json" "${las[@]}"
echo "== 3dfier (reference_3dfier/testarea.json)"
"$metrics" "$data/reference_3dfier/testarea.json" "${las[@]}"
echo "work dir: $work"
