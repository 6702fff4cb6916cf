#!/usr/bin/env bash
# Truth campus (issue 12): the whole pipeline on the full-size acceptance campus, scored against
# the generator's exact truth. One run (no timing: the table is accuracy, not speed):
#   geolift-synth --acceptance full (OSM-style overlapping lawns and footways, a third of the
#   buildings without a height attribute, street-level SfM points on facades and ground only,
#   gcp_noisy_2d.csv: two foot corners per building clicked on the 2D map with 1 m independent
#   error per coordinate (BENCH_GCP=gcp_noisy.csv: the same clicks with heights, each with its own
#   1 m error), truth/ depth and label maps); then init, ingest gis, ingest sfm,
#   align --gcp GCP, lift, align --icp, lift, context --all; and
#   geolift-synth-score after the GCP alignment and at the end (alignment at the site's edges,
#   ground and roof heights, depth delta < 1.25, median |relative error|, label agreement), with
#   the targets of issue 12 and PASS/FAIL.
#   Then the demo campus: examples/synthetic_campus ingested, aligned (gcp_2d.csv) and lifted as
#   scripts/demo.sh does it, scored (target: no ground polygon more than 0.1 m from its true
#   height, no building base off the ground).
# A failing pipeline step is reported and the run goes on with what there is.
#
# Usage: bench/run_truth_campus.sh [BUILD_DIR]      (default: build)
#   BENCH_WORK=DIR  work directory (default: a new /tmp/bench-truth.XXXXXX, removed at the end
#                   unless BENCH_KEEP=1); its GEOLIFT_HOME is BENCH_WORK/home (stopped at the end)
#   BENCH_SCENE=acceptance-small  the test's small scene instead of the full one
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
[[ $build = /* ]] || build="$PWD/$build"
geolift="$build/bin/geolift"
synth="$build/bin/geolift-synth"
score="$build/bin/geolift-synth-score"
for b in "$geolift" "$synth" "$score"; do
  [[ -x $b ]] || { echo "missing $b: cmake --build $build --target geolift geolift-full geolift-synth geolift-synth-score" >&2; exit 1; }
done
scene=${BENCH_SCENE:-acceptance-full}
size=${scene#acceptance-}

work=${BENCH_WORK:-$(mktemp -d /tmp/bench-truth.XXXXXX)}
mkdir -p "$work"
export GEOLIFT_HOME="$work/home"
cleanup() {
  "$geolift" db stop >/dev/null 2>&1 || true
  if [[ -z ${BENCH_WORK:-} && ${BENCH_KEEP:-0} != 1 ]]; then rm -rf "$work"; fi
}
trap cleanup EXIT

step() {  # a pipeline step, timed; a failure is reported, not fatal
  local t0=$SECONDS
  echo "+ geolift $*" >&2
  if ! "$geolift" "$@" >"$work/last.out" 2>"$work/last.err"; then
    echo "  FAILED (exit $?): $(tail -3 "$work/last.err")" >&2
    return 1
  fi
  tail -2 "$work/last.err" | sed 's/^/  /' >&2
  echo "  ($((SECONDS - t0)) s)" >&2
}

echo "== machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); commit $(git -C "$root" rev-parse --short HEAD); $(date -u +%FT%TZ)"
echo "== scene: $scene"
t0=$SECONDS
"$synth" --out "$work/campus" --acceptance "$size"
echo "  (generated with truth maps in $((SECONDS - t0)) s)"
"$geolift" db start >/dev/null
step init --crs EPSG:28992
step ingest gis "$work/campus/map.geojson" --label-field class --height-field height_m --replace
step ingest sfm "$work/campus/sfm" --name campus --replace
db=$("$geolift" db url)
gcp_file="${BENCH_GCP:-gcp_noisy_2d.csv}"
if step align campus --gcp "$work/campus/$gcp_file"; then
  echo "== after align --gcp $gcp_file:"
  "$score" --scene "$scene" --db "$db" --recon campus --alignment-only
fi
step lift || true
step align campus --icp || true
step lift || true
step context --all --out "$work/context" || true
echo "== truth campus, end of the pipeline (alignment after ICP):"
"$score" --scene "$scene" --db "$db" --recon campus --context "$work/context"

echo
echo "== demo campus (examples/synthetic_campus as scripts/demo.sh lifts it), in a project of its own"
"$geolift" db stop >/dev/null
export GEOLIFT_HOME="$work/home-demo"
"$geolift" db start >/dev/null
step init --crs EPSG:28992
step ingest gis "$root/examples/synthetic_campus/map.geojson" --label-field class --height-field height_m --replace
step ingest sfm "$root/examples/synthetic_campus/sfm" --name synthetic_campus --replace
step align synthetic_campus --gcp "$root/examples/synthetic_campus/gcp_2d.csv" || true
step lift || true
"$score" --scene default --db "$("$geolift" db url)" --recon synthetic_campus
echo "   (demo targets: ground max |error| <= 0.1 m and building bases max |error| <= 0.1 m)"
