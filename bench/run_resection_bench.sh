#!/usr/bin/env bash
# Resection benchmark (issue 15): geolift resection, with and without the map's tests, beside
# COLMAP 3.8's image_registrator (Debian colmap, CPU) on the same photos and the same database, on
# two synthetic campuses whose database is built from the exact geometry (geolift-synth --photos):
# the normal one and one with a row of identical buildings (--repeated-facades), where a wrong pose
# has many inliers, and the same row with an annex before every second twin (--row-annexes: the same
# design in different surroundings), and the same row with buildings across the street from it
# (--row-across: every test photo taken from a passage between them, where the spots that make the
# same photo before the other twins are inside the buildings across, out of the photo's view, so
# that only the map can rule them out). Test photos are taken away from the database cameras; their exact poses score
# every method at 0.25 m / 2 deg and 0.5 m / 5 deg (bench/score_resection.py). COLMAP gets each
# photo's true intrinsics and the scene's exact SfM-to-map similarity (geolift uses its own GCP
# alignment): where they differ, COLMAP has the advantage.
# Usage: bench/run_resection_bench.sh [TEST_PHOTOS]   (default 20 per scene)
#   BENCH_BUILD=DIR (default build): the build folder whose bin/ holds geolift and geolift-synth
#   BENCH_SCENES="campus repeated annexes across" (the default): the scenes to run
set -euo pipefail
cd "$(dirname "$0")/.."
photos="${1:-20}"
build="${BENCH_BUILD:-$PWD/build}"  # a copy of build/ keeps the run safe from rebuilds
geolift="$build/bin/geolift"
synth="$build/bin/geolift-synth"
score=(/usr/bin/python3 "$PWD/bench/score_resection.py")
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-resection-bench.XXXXXX)}"
unset GEOLIFT_DB
echo "work folder: $work" >&2
source bench/bench_lib.sh

run_scene() {  # NAME GENERATOR-FLAGS...
  local name=$1
  shift
  local scene="$work/$name"
  [ -d "$scene/test_photos" ] || "$synth" --out "$scene" --photos --test-photos "$photos" "$@" >&2
  export GEOLIFT_HOME="$work/home_$name"
  if [ ! -f "$work/$name.lifted" ]; then
    "$geolift" -q init --crs EPSG:28992 >/dev/null
    "$geolift" -q ingest gis "$scene/map.geojson" --label-field class --height-field height_m --replace >/dev/null
    "$geolift" -q ingest sfm "$scene/photos/sparse" --name photos --replace >/dev/null
    "$geolift" -q align photos --gcp "$scene/gcp.csv" >/dev/null
    "$geolift" -q images >/dev/null
    "$geolift" -q lift >/dev/null
    touch "$work/$name.lifted"
  fi
  for mode in map map-no-guided map-no-twin-shifts no-gis; do
    local flags=()
    [ "$mode" = no-gis ] && flags=(--no-gis)
    [ "$mode" = map-no-guided ] && flags=(--no-guided)
    [ "$mode" = map-no-twin-shifts ] && flags=(--no-twin-shifts)
    "$geolift" -q resection "$scene/test_photos/images" --reconstruction photos --retry \
      --camera "$scene/test_photos/ground_truth" --json "${flags[@]}" > "$work/$name.$mode.json" || true
    echo "$name geolift-$mode $("${score[@]}" "$scene" geolift "$work/$name.$mode.json")"
  done
  if command -v colmap >/dev/null; then
    colmap_register_test_photos "$scene/photos/database.db" "$scene/photos/sparse" "$scene" \
      "$work/$name.colmap"
    read -r t0 t1 < "$work/$name.colmap/times"
    local per_photo
    per_photo=$(/usr/bin/python3 -c "print(($t1 - $t0) / $photos)")
    echo "$name colmap $("${score[@]}" "$scene" colmap "$work/$name.colmap/sparse_out/images.txt") colmap_seconds_per_photo=$per_photo"
  else
    echo "$name colmap skipped: colmap is not installed"
  fi
}

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1 /proc/loadavg)"
for scene in ${BENCH_SCENES:-campus repeated annexes across}; do
  case "$scene" in
    campus) run_scene campus --seed 1 ;;
    repeated) run_scene repeated --seed 1 --repeated-facades 4 --cameras 30 ;;
    annexes) run_scene annexes --seed 1 --repeated-facades 4 --row-annexes --cameras 30 ;;
    across) run_scene across --seed 1 --repeated-facades 4 --row-across --cameras 30 ;;
    *) echo "unknown scene $scene (campus, repeated, annexes, across)" >&2; exit 2 ;;
  esac
done
