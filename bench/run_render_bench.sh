#!/usr/bin/env bash
# Render and context benchmark (issue 5), on a fresh embedded PostGIS in its own GEOLIFT_HOME:
#   0. the lifted Delft model: init, the 12 BGT layers, both AHN3 clouds (EPSG:7415), geolift lift;
#   1. frames: geolift-bench-render frames (1920 x 1080 street cameras: the plain single-threaded
#      rtcIntersect1 loop, RayScene::Render single/packet16/stream at 1 and 2 threads, the model
#      x16 and x256 with BVH build times);
#   2. batch: N posed 1080p images (jittered street cameras, geolift-bench-render cameras, then
#      geolift image add each) and geolift context --all --outputs depth,normals,labels into a
#      fresh folder, uncompressed and with --compress, interleaved trials, `sync` before each; the
#      time of the command and the time until its data is on disk (the command plus a `sync`).
#
# Usage: bench/run_render_bench.sh [BUILD_DIR] [TRIALS]     (defaults: build, 5)
#   BENCH_DATA=full|examples   full: ../shared/data/delft (AHN3 crops, 849k points; default);
#                              examples: examples/delft (the thinned clouds, as scripts/demo.sh)
#   BENCH_IMAGES=500           posed images in the batch (fewer when the disk is short)
#   BENCH_BATCH_TRIALS=3       trials of each batch variant
#   BENCH_PARTS="frames batch" which parts to run
#   BENCH_REPLICAS=16,256,400  copies of the model for the scaling table (squares)
#   BENCH_BEFORE_BIN=PATH      also time the batch with this geolift binary (e.g. one built from
#                              the previous commit), interleaved with the others
#   BENCH_WORK=DIR             work folder (default a new /tmp/bench-render.XXXXXX; removed at the
#                              end unless BENCH_KEEP=1); the context output goes there too
# Prints the tables; the raw results are in BENCH_WORK/frames.json and BENCH_WORK/batch.txt.
set -euo pipefail
cd "$(dirname "$0")/.."

trials=5
build=build
for a in "$@"; do
  if [[ $a =~ ^[0-9]+$ ]]; then trials=$a; else build=$a; fi
done
geolift=$(realpath "$build/bin/geolift")
bench=$(realpath "$build/bin/geolift-bench-render")
[ -x "$geolift" ] && [ -x "$bench" ] || { echo "build $build first (geolift, geolift-bench-render)" >&2; exit 2; }
images="${BENCH_IMAGES:-500}"
batch_trials="${BENCH_BATCH_TRIALS:-3}"
parts="${BENCH_PARTS:-frames batch}"
data_kind="${BENCH_DATA:-full}"
source bench/bench_lib.sh
bench_workspace bench-render

cleanup() {
  local ok=1
  if [ -d "$GEOLIFT_HOME/pgdata" ]; then
    "$geolift" -q db stop >/dev/null 2>&1 || true
    [ -f "$GEOLIFT_HOME/pgdata/postmaster.pid" ] && ok=0
  fi
  if [ -z "${BENCH_KEEP:-}" ] && [ "$ok" = 1 ]; then rm -rf "$work"; fi
}
trap cleanup EXIT

# --- 0. the lifted Delft model -------------------------------------------------------------------
lift_delft_model "$data_kind"
log "lifted: $(jq -r '"\(.features) features, \(.triangles) triangles"' "$work/lift.json")"

# --- 1. frames -----------------------------------------------------------------------------------
if [[ " $parts " == *" frames "* ]]; then
  log "frames: $trials trials"
  "$bench" frames "$url" --trials "$trials" --replicas "${BENCH_REPLICAS:-16,256,400}" --per-output \
    --json "$work/frames.json" | tee "$work/frames.txt"
fi

# --- 2. the batch --------------------------------------------------------------------------------
median() { sort -g | awk '{a[NR]=$1} END {if (NR == 0) print "-"; else if (NR % 2) print a[(NR+1)/2]; else printf "%.3f\n", (a[NR/2]+a[NR/2+1])/2}'; }
if [[ " $parts " == *" batch "* ]]; then
  # 35.2 MB per uncompressed 1080p image (depth 8.3 + normals 24.9 + labels 2.1), plus 10% room.
  free_mb=$(df -Pm "$work" | awk 'NR == 2 {print $4}')
  need_mb=$(awk -v n="$images" 'BEGIN {printf "%d", n * 35.2 * 1.1}')
  if [ "$free_mb" -lt "$need_mb" ]; then
    images=$(awk -v f="$free_mb" 'BEGIN {printf "%d", f / (35.2 * 1.1)}')
    log "only $free_mb MB free: the batch is cut to $images images"
  fi
  log "batch: $images posed 1080p images"
  rm -rf "$work/cameras"
  "$bench" cameras "$url" --out "$work/cameras" --count "$images"
  t0=$EPOCHREALTIME
  for f in "$work"/cameras/*.json; do G image add "$f" >/dev/null; done
  log "added $images posed images in $(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN {printf "%.1f", b - a}') s"

  declare -A T
  out="$work/context"
  variants=(npy npz)
  [ -n "${BENCH_BEFORE_BIN:-}" ] && variants+=(npy_before)
  for ((i = 0; i < batch_trials; i++)); do
    for variant in "${variants[@]}"; do
      rm -rf "$out"
      sync
      extra=()
      [ "$variant" = npz ] && extra=(--compress)
      bin=$geolift
      [ "$variant" = npy_before ] && bin=$BENCH_BEFORE_BIN
      t0=$EPOCHREALTIME
      "$bin" -q context --all --out "$out" --outputs depth,normals,labels "${extra[@]}" --json >"$work/context.$variant.json"
      t1=$EPOCHREALTIME
      sync
      t2=$EPOCHREALTIME
      T[$variant.cmd]+="$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f", b - a}') "
      T[$variant.durable]+="$(awk -v a="$t0" -v b="$t2" 'BEGIN {printf "%.3f", b - a}') "
      T[$variant.mb]+="$(du -sm "$out" | cut -f1) "
      T[$variant.render]+="$(jq -r '.render_seconds' "$work/context.$variant.json") "
      T[$variant.write]+="$(jq -r '.write_seconds' "$work/context.$variant.json") "
      log "  $variant trial $((i + 1)): $(jq -r '"\(.rendered) images in \(.seconds | . * 100 | round / 100) s"' "$work/context.$variant.json"), + sync $(awk -v a="$t1" -v b="$t2" 'BEGIN {printf "%.1f", b - a}') s"
    done
  done
  rm -rf "$out"
  {
    echo
    echo "geolift context --all --outputs depth,normals,labels: $images posed 1920 x 1080 images, median of $batch_trials"
    echo "| output | command s | images/s | command + sync s | images/s to disk | MB per image | disk MB | render s (summed) | write s (summed) |"
    echo "|---|---|---|---|---|---|---|---|---|"
    for variant in "${variants[@]}"; do
      cmd=$(printf '%s\n' ${T[$variant.cmd]} | median)
      dur=$(printf '%s\n' ${T[$variant.durable]} | median)
      mb=$(printf '%s\n' ${T[$variant.mb]} | median)
      rs=$(printf '%s\n' ${T[$variant.render]} | median)
      ws=$(printf '%s\n' ${T[$variant.write]} | median)
      case $variant in
        npz) name="--compress (context.npz)" ;;
        npy_before) name="npy, $(basename "$BENCH_BEFORE_BIN") (before)" ;;
        *) name="npy (uncompressed)" ;;
      esac
      awk -v n="$images" -v c="$cmd" -v d="$dur" -v m="$mb" -v rs="$rs" -v ws="$ws" -v name="$name" \
        'BEGIN {printf "| %s | %.2f | %.1f | %.2f | %.1f | %.1f | %d | %.1f | %.1f |\n", name, c, n / c, d, n / d, m / n, m, rs, ws}'
    done
    for variant in "${variants[@]}"; do echo "(trials, command s, $variant: ${T[$variant.cmd]})"; done
  } | tee "$work/batch.txt"
fi
