#!/usr/bin/env bash
# Synthetic photos through COLMAP (issue 15): the database a user would build from the rendered
# campus photos with COLMAP 3.8 on the CPU (Debian's `colmap`), next to the one geolift-synth builds
# from the exact geometry (photos/database.db, photos/sparse/). One run, bounded in time:
#   geolift-synth: a small campus (200 m x 200 m, 6 buildings), 30 ground cameras 4 m apart on a
#     walk round one block, looking into it (--block-walk), all with one camera's intrinsics
#     (--same-camera, as one phone), 1024 x 768 photos, 4 test photos;
#   colmap feature_extractor (--SiftExtraction.use_gpu 0; --ImageReader.single_camera 1, the
#     default model SIMPLE_RADIAL, no focal prior: the photos carry no EXIF), exhaustive_matcher
#     (--SiftMatching.use_gpu 0), mapper, model_converter to text, model_analyzer; then
#     geolift-bench-synth-photos compare: the model's cameras against the true poses (the best
#     similarity's residuals).
# Each step gets at most BENCH_STEP_LIMIT seconds (default 900); the script prints each step's
# wall time and where the model is.
#
# Usage: bench/build_synth_colmap.sh [BUILD_DIR]     (default: build)
#   BENCH_WORK=DIR  work directory (default: a new /tmp/bench-synth-colmap.XXXXXX, kept: it holds
#                   the model)
#   BENCH_CAMERAS=N, BENCH_STEP_M=M  the walk (default 30 cameras, 4 m)
#   BENCH_TEST_PHOTOS=N  test photos (default 4)
#   BENCH_THREADS=N COLMAP's threads (default: 2)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
[[ $build = /* ]] || build="$PWD/$build"
synth="$build/bin/geolift-synth"
compare="$build/bin/geolift-bench-synth-photos"
for b in "$synth" "$compare"; do
  [[ -x $b ]] || { echo "missing $b: cmake --build $build --target geolift-synth geolift-bench-synth-photos" >&2; exit 1; }
done
command -v colmap >/dev/null || { echo "colmap is not installed (Debian: apt-get install colmap)" >&2; exit 1; }

work=${BENCH_WORK:-$(mktemp -d /tmp/bench-synth-colmap.XXXXXX)}
mkdir -p "$work"
limit=${BENCH_STEP_LIMIT:-900}
threads=${BENCH_THREADS:-2}
export QT_QPA_PLATFORM=offscreen  # COLMAP's command line still loads Qt; no display here

seconds() { date +%s.%N; }
# step NAME COMMAND...: runs it under `timeout`, its output to $work/NAME.log, and reports its time.
step() {
  local name=$1
  shift
  local start end
  start=$(seconds)
  if ! timeout "$limit" "$@" >"$work/$name.log" 2>&1; then
    echo "$name failed or took longer than $limit s; see $work/$name.log" >&2
    tail -5 "$work/$name.log" >&2
    exit 1
  fi
  end=$(seconds)
  printf '%-20s %8.1f s\n' "$name" "$(echo "$end - $start" | bc)"
}

scene="$work/scene"
rm -rf "$scene"
step geolift-synth "$synth" --out "$scene" --seed 15 --site-size 200,200 --buildings 6 \
  --cameras "${BENCH_CAMERAS:-30}" --camera-step "${BENCH_STEP_M:-4}" --block-walk --same-camera \
  --photos --test-photos "${BENCH_TEST_PHOTOS:-4}"
grep -h "^wrote" "$work/geolift-synth.log" | sed 's/^/  /'

colmap_dir="$work/colmap"
rm -rf "$colmap_dir"
mkdir -p "$colmap_dir/sparse"
db="$colmap_dir/database.db"
images="$scene/photos/images"
step feature_extractor colmap feature_extractor --database_path "$db" --image_path "$images" \
  --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$threads"
step exhaustive_matcher colmap exhaustive_matcher --database_path "$db" \
  --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$threads"
step mapper colmap mapper --database_path "$db" --image_path "$images" \
  --output_path "$colmap_dir/sparse" --Mapper.num_threads "$threads"
models=$(find "$colmap_dir/sparse" -mindepth 1 -maxdepth 1 -type d | sort)
[[ -n $models ]] || { echo "the mapper made no model; see $work/mapper.log" >&2; exit 1; }
for model in $models; do
  step "model_converter_$(basename "$model")" colmap model_converter --input_path "$model" \
    --output_path "$model" --output_type TXT
  colmap model_analyzer --path "$model" 2>&1 |
    grep -E "Cameras|Registered images|Points|Observations|Mean track length|Mean reprojection" |
    sed "s|^|  $(basename "$model"): |"
  "$compare" compare "$model" "$scene" | sed "s|^|  $(basename "$model") against the truth: |"
done
echo "COLMAP database: $db"
echo "COLMAP model(s): $models (text and binary; images in $images)"
echo "exact-geometry database: $scene/photos/database.db, model $scene/photos/sparse"
echo "test photos: $scene/test_photos/images, their poses in $scene/test_photos/ground_truth"
