#!/usr/bin/env bash
# seg-context benchmark (issue 16, section 5): the whole feature stack of 1080p frames of the lifted
# Delft model, on a fresh embedded PostGIS in its own GEOLIFT_HOME.
#   0. the lifted Delft model (bench_lib.sh lift_delft_model) and N posed 1920 x 1080 street cameras
#      (geolift-bench-render cameras, f = 1350 px: 5 degrees = 118 px), geolift image add each;
#   1. geolift seg-context --image NAME --jobs J --json for every camera, TRIALS times, J = 1 and 2:
#      compute_ms is the stack (16 label discs, 12 normal discs, 9 depth-HOG channels, 1 detection
#      channel from a DETS.json of 20 boxes per image), without the rays (render_ms) and the files;
#   2. geolift-bench-seg-context on the first camera's maps (geolift render --outputs
#      depth,normals,labels), at 1 and 2 threads: the stack and its parts, wall and CPU time (on a
#      machine shared with other work the wall time waits for the CPU; the CPU time much less).
# Usage: bench/run_seg_context_bench.sh [BUILD_DIR] [TRIALS]     (defaults: build, 5)
#   BENCH_DATA=examples|full   (default examples: the thinned clouds, as scripts/demo.sh)
#   BENCH_IMAGES=5             cameras
#   BENCH_WORK=DIR             work folder (default a new /tmp/bench-seg.XXXXXX, removed at the end
#                              unless BENCH_KEEP=1)
# Prints a table of medians (ms per frame) and writes the raw numbers to BENCH_WORK/seg.txt.
set -euo pipefail
cd "$(dirname "$0")/.."

trials=5 build=build
for a in "$@"; do [[ $a =~ ^[0-9]+$ ]] && trials=$a || build=$a; done
geolift=$(realpath "$build/bin/geolift")
bench=$(realpath "$build/bin/geolift-bench-render")
parts=$(realpath "$build/bin/geolift-bench-seg-context")
if [ ! -x "$geolift" ] || [ ! -x "$bench" ] || [ ! -x "$parts" ]; then
  echo "build $build first: geolift, geolift-bench-render, geolift-bench-seg-context" >&2
  exit 2
fi
images="${BENCH_IMAGES:-5}"
source bench/bench_lib.sh
bench_workspace bench-seg

trap bench_cleanup EXIT

lift_delft_model "${BENCH_DATA:-examples}"
rm -rf "$work/cameras"
"$bench" cameras "$url" --out "$work/cameras" --count "$images" >/dev/null
names=()
for f in "$work"/cameras/*.json; do
  G image add "$f" >/dev/null
  names+=("$(jq -r .name "$f")")
done
# 20 boxes per image, pedestrian-sized, spread over the frame.
python3 - "$work/dets.json" "${names[@]}" <<'PY'
import json, random, sys
random.seed(1)
out = {"images": []}
for name in sys.argv[2:]:
    dets = []
    for _ in range(20):
        x, y, h = random.uniform(0, 1800), random.uniform(300, 900), random.uniform(60, 400)
        dets.append({"box": [x, y, x + 0.4 * h, y + h], "score": random.uniform(-1, 1)})
    out["images"].append({"image": name, "detections": dets})
json.dump(out, open(sys.argv[1], "w"))
PY
log "seg-context: ${#names[@]} cameras x $trials trials, 1 and 2 threads"
: >"$work/seg.txt"
for t in $(seq "$trials"); do
  for jobs in 1 2; do
    for n in "${names[@]}"; do
      start=$(date +%s.%N)
      r=$(G seg-context --image "$n" --out "$work/seg/$n" --detections "$work/dets.json" \
            --jobs "$jobs" --json)
      end=$(date +%s.%N)
      echo "$jobs $(jq -r '"\(.compute_ms) \(.render_ms) \(.width)x\(.height) \(.channels) \(.write_ms)"' <<<"$r") $(echo "($end - $start) * 1000" | bc)" >>"$work/seg.txt"
    done
  done
done
python3 - "$work/seg.txt" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
print("| threads | frames | size | channels | stack ms (median) | min | max | rays ms | float16 file ms | command ms |")
print("|---|---|---|---|---|---|---|---|---|---|")
for jobs in ("1", "2"):
    r = [x for x in rows if x[0] == jobs]
    c = [float(x[1]) for x in r]
    print(f"| {jobs} | {len(r)} | {r[0][3]} | {r[0][4]} | {statistics.median(c):.1f} | {min(c):.1f} | "
          f"{max(c):.1f} | {statistics.median(float(x[2]) for x in r):.1f} | "
          f"{statistics.median(float(x[5]) for x in r):.0f} | {statistics.median(float(x[6]) for x in r):.0f} |")
PY
G render --image "${names[0]}" --out "$work/maps0" --outputs depth,normals,labels >/dev/null
focal=$(jq -r '.params[0]' "$(ls "$work"/cameras/*.json | head -1)")
for jobs in 1 2; do
  echo
  "$parts" "$work/maps0" --focal "$focal" --trials "$((trials * 3))" --threads "$jobs"
done
echo
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"
