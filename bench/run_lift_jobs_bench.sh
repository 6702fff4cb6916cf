#!/usr/bin/env bash
# Sharded lift benchmark (issue 17, "Scale, measured"): the TU Delft campus footprints xSCALE
# (bench_lib.sh campus_copies; x100: 152,900 features) in a fresh embedded PostGIS of its own:
#   1. plain `geolift lift`: pinned to core 0 (taskset -c 0), and unpinned (both cores);
#   2. a lift job (`geolift jobs submit lift --tile-m TILE`, timed on its own: it reads the map
#      once) run by 1 worker pinned to core 0, then a new job run by 2 workers pinned to cores 0
#      and 1;
#   3. the database's share: CPU time of the workspace's postgres processes over each run
#      (bench_lib.sh pg_cpu_ticks) against the geolift processes' (/usr/bin/time);
#   4. after each job: `geolift lift check --job ID` (closed solids, cracks) and the md5 of every
#      stored mesh against plain lift's (they must be equal: the run fails otherwise).
#
# Usage: bench/run_lift_jobs_bench.sh [SCALE]      (default 100)
#   BENCH_BUILD=/work/main/build   the build whose bin/ holds geolift
#   BENCH_TRIALS=1                 trials of each variant (interleaved); medians are reported
#   BENCH_TILE_M=500               the job's --tile-m
#   BENCH_WORK=DIR                 work folder (default a new /tmp/bench-lift-jobs.XXXXXX; removed
#                                  at the end unless BENCH_KEEP=1)
# Prints the table; the raw per-trial lines are in BENCH_WORK/trials.txt.
set -euo pipefail
cd "$(dirname "$0")/.."

scale="${1:-100}"
build="${BENCH_BUILD:-/work/main/build}"
trials="${BENCH_TRIALS:-1}"
tile_m="${BENCH_TILE_M:-500}"
geolift=$(realpath "$build/bin/geolift")
[ -x "$geolift" ] || { echo "no geolift in $build/bin" >&2; exit 2; }
source bench/bench_lib.sh
bench_workspace bench-lift-jobs
trap bench_cleanup EXIT

# --- 0. the map ----------------------------------------------------------------------------------
gpkg="$work/tudcampus_x$scale.gpkg"
campus_copies "$shared/tudcampus/tudcampus.geojson" "$scale" "$gpkg"
G init --crs EPSG:28992 >/dev/null
G ingest gis "$gpkg" --label building >/dev/null
url=$(G db url)
log "campus x$scale: $(psql -X -q -A -t "$url" -c 'SELECT count(*) FROM geolift.features') features"

tick=$(getconf CLK_TCK)
secs() { awk -v a="$1" -v b="$2" 'BEGIN {printf "%.3f", b - a}'; }
cpu_of() { cat "$@" | awk '{s += $1 + $2} END {printf "%.2f", s}'; }
digest() {
  psql -X -q -A -t "$url" -c "SELECT md5(string_agg(md5(ST_AsEWKB(geom)::text || triangle_kinds::text
    || rule || height_source || coalesce(roof_height_m::text, '-') || coalesce(base_height_m::text, '-')),
    ',' ORDER BY feature_id)) FROM geolift.meshes"
}

# run_variant NAME: one trial; appends "NAME wall_s geolift_cpu_s pg_cpu_s units submit_s" to
# trials.txt.
run_variant() {
  local name=$1 p0 p1 t0 t1 id= units=0 submit_s=0
  rm -f "$work"/time.*
  case $name in
    worker1 | worker2)
      t0=$EPOCHREALTIME
      read -r id units < <(G jobs submit lift --tile-m "$tile_m" --json | jq -r '"\(.job) \(.units)"')
      submit_s=$(secs "$t0" "$EPOCHREALTIME")
      psql -X -q "$url" -c 'TRUNCATE geolift.meshes' >/dev/null
      ;;
  esac
  sync
  # A second for the backends of what ran before (psql, lift check) to end and be reaped, so that
  # their CPU is not counted here; and another after the run for its own.
  sleep 1
  p0=$(pg_cpu_ticks)
  t0=$EPOCHREALTIME
  case $name in
    lift1) /usr/bin/time -f '%U %S' -o "$work/time.0" taskset -c 0 "$geolift" -q lift >/dev/null ;;
    lift2) /usr/bin/time -f '%U %S' -o "$work/time.0" "$geolift" -q lift >/dev/null ;;
    worker1) /usr/bin/time -f '%U %S' -o "$work/time.0" taskset -c 0 "$geolift" -q worker --job "$id" \
      --jobs 1 >/dev/null 2>"$work/worker.log" ;;
    worker2)
      /usr/bin/time -f '%U %S' -o "$work/time.0" taskset -c 0 "$geolift" -q worker --job "$id" \
        --jobs 1 >/dev/null 2>"$work/worker0.log" &
      /usr/bin/time -f '%U %S' -o "$work/time.1" taskset -c 1 "$geolift" -q worker --job "$id" \
        --jobs 1 >/dev/null 2>"$work/worker1.log" &
      wait
      ;;
  esac
  t1=$EPOCHREALTIME
  sleep 1
  p1=$(pg_cpu_ticks)
  case $name in
    lift1 | lift2) [ -n "${plain:-}" ] || plain=$(digest) ;;
    worker1 | worker2)
      G lift check --job "$id" --json >"$work/check.$name.json"
      [ "$(digest)" = "$plain" ] || { log "$name: the job's meshes are not plain lift's"; exit 1; }
      ;;
  esac
  echo "$name $(secs "$t0" "$t1") $(cpu_of "$work"/time.*) $(awk -v a="$p0" -v b="$p1" -v t="$tick" 'BEGIN {printf "%.2f", (b - a) / t}') $units $submit_s" |
    tee -a "$work/trials.txt" >&2
}

variants=(lift1 lift2 worker1 worker2)
run_interleaved_trials "${variants[@]}"

median() { sort -g | awk '{a[NR]=$1} END {if (NR % 2) print a[(NR+1)/2]; else printf "%.3f\n", (a[NR/2]+a[NR/2+1])/2}'; }
col() { awk -v n="$1" -v c="$2" '$1 == n {print $c}' "$work/trials.txt" | median; }
{
  echo
  echo "campus x$scale ($(psql -X -q -A -t "$url" -c 'SELECT count(*) FROM geolift.features') features), --tile-m $tile_m ($(col worker2 5) units), median of $trials; $(nproc) cores; $(date -u +%F)"
  echo "| run | wall s | speed-up vs pinned plain lift | speed-up vs 1 worker | geolift CPU s | postgres CPU s | postgres share of CPU |"
  echo "|---|---|---|---|---|---|---|"
  l1=$(col lift1 2)
  w1=$(col worker1 2)
  for v in "${variants[@]}"; do
    case $v in
      lift1) name='`taskset -c 0 geolift lift`' ;;
      lift2) name='`geolift lift` (2 cores)' ;;
      worker1) name='1 worker: `taskset -c 0 geolift worker --job ID --jobs 1`' ;;
      worker2) name='2 workers: `taskset -c 0\\|1 geolift worker --job ID --jobs 1` each' ;;
    esac
    awk -v w="$(col "$v" 2)" -v g="$(col "$v" 3)" -v p="$(col "$v" 4)" -v l1="$l1" -v w1="$w1" \
      -v name="$name" \
      'BEGIN {printf "| %s | %.2f | %.2fx | %.2fx | %.2f | %.2f | %.1f%% |\n", name, w, l1 / w, w1 / w, g, p, 100 * p / (g + p)}'
  done
  echo "(\`geolift jobs submit lift\`, which reads the map once: $(col worker2 6) s, not in the workers' times.)"
  echo "lift check --job of the 2-worker job: $(jq -c '{buildings, closed_solids, open_solids, crack_edges}' "$work/check.worker2.json")"
  echo "(trials: name wall_s geolift_cpu_s postgres_cpu_s units submit_s)"
  cat "$work/trials.txt"
}
