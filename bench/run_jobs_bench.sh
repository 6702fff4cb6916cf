#!/usr/bin/env bash
# Context jobs benchmark (issue 17, "Scale, measured"), on a fresh embedded PostGIS in its own
# GEOLIFT_HOME:
#   0. the lifted Delft model (bench_lib.sh lift_delft_model full) and IMAGES posed street images
#      (geolift-bench-render cameras at BENCH_WIDTH x BENCH_HEIGHT, then geolift image add each);
#   1. plain `geolift context --all` of the same images: pinned to core 0 with --jobs 1, and
#      unpinned with --jobs 2;
#   2. one context job (`geolift jobs submit context --all`) run by 1 worker pinned to core 0
#      (`taskset -c 0 geolift worker --job ID --jobs 1`), then the same images as a new job (new
#      --out) run by 2 workers pinned to cores 0 and 1, --jobs 1 each;
#   3. the database's share: CPU time (utime + stime) of the workspace's postgres processes over
#      each run, read from /proc (the postmaster's own and its reaped children's cutime + cstime,
#      plus the live backends), against the CPU time of the geolift processes (/usr/bin/time);
#   4. the size of the main tables (pg_total_relation_size) and their rows, for docs/capacity.md.
# Outputs are kept small: --outputs depth,labels.
#
# Usage: bench/run_jobs_bench.sh [IMAGES]          (default 2000)
#   BENCH_BUILD=/work/main/build   the build whose bin/ holds geolift and geolift-bench-render
#   BENCH_TRIALS=3                 trials of each variant (interleaved); medians are reported
#   BENCH_WIDTH=640 BENCH_HEIGHT=480 BENCH_FOCAL=450   the image size (1080p with 1920/1080/1350)
#   BENCH_WORK=DIR                 work folder (default a new /tmp/bench-jobs.XXXXXX; removed at
#                                  the end unless BENCH_KEEP=1)
# Prints the tables; the raw per-trial lines are in BENCH_WORK/trials.txt.
set -euo pipefail
cd "$(dirname "$0")/.."

images="${1:-2000}"
build="${BENCH_BUILD:-/work/main/build}"
trials="${BENCH_TRIALS:-3}"
width="${BENCH_WIDTH:-640}"
height="${BENCH_HEIGHT:-480}"
focal="${BENCH_FOCAL:-450}"
geolift=$(realpath "$build/bin/geolift")
bench=$(realpath "$build/bin/geolift-bench-render")
[ -x "$geolift" ] && [ -x "$bench" ] || { echo "no geolift / geolift-bench-render in $build/bin" >&2; exit 2; }
source bench/bench_lib.sh
bench_workspace bench-jobs
trap bench_cleanup EXIT

# --- 0. the model and the posed images -----------------------------------------------------------
lift_delft_model full
log "lifted: $(jq -r '"\(.features) features, \(.triangles) triangles"' "$work/lift.json")"
"$bench" cameras "$url" --out "$work/cameras" --count "$images" --width "$width" --height "$height" \
  --focal "$focal" >/dev/null
t0=$EPOCHREALTIME
# Two at a time: each add is a process and a connection; the order does not matter.
find "$work/cameras" -name '*.json' -print0 | xargs -0 -n 20 -P 2 sh -c \
  'for f; do "$0" -q image add "$f" >/dev/null || exit 1; done' "$geolift"
log "added $images posed ${width}x${height} images in $(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN {printf "%.1f", b - a}') s"

# --- helpers --------------------------------------------------------------------------------------
# pg_cpu_ticks (bench_lib.sh): the database's CPU.
tick=$(getconf CLK_TCK)
secs() { awk -v a="$1" -v b="$2" 'BEGIN {printf "%.3f", b - a}'; }
# cpu_of FILE...: the summed user + system seconds of /usr/bin/time -f '%U %S' files.
cpu_of() { cat "$@" | awk '{s += $1 + $2} END {printf "%.2f", s}'; }

# run_variant NAME: one trial; appends "NAME wall_s geolift_cpu_s pg_cpu_s wal_bytes" to
# trials.txt (the WAL the run wrote, from pg_current_wal_lsn before and after).
run_variant() {
  local name=$1 out="$work/out.$1" p0 p1 t0 t1 id= wal0
  rm -rf "$out" "$work"/time.*
  sync
  case $name in
    worker1 | worker2)
      id=$(G jobs submit context --all --out "$out" --outputs depth,labels --json | jq -r '.job')
      ;;
  esac
  wal0=$(psql -X -q -A -t "$url" -c 'SELECT pg_current_wal_lsn()')
  p0=$(pg_cpu_ticks)
  t0=$EPOCHREALTIME
  case $name in
    context1) /usr/bin/time -f '%U %S' -o "$work/time.0" taskset -c 0 "$geolift" -q context --all \
      --out "$out" --outputs depth,labels --jobs 1 >/dev/null ;;
    context2) /usr/bin/time -f '%U %S' -o "$work/time.0" "$geolift" -q context --all \
      --out "$out" --outputs depth,labels --jobs 2 >/dev/null ;;
    worker1) /usr/bin/time -f '%U %S' -o "$work/time.0" taskset -c 0 "$geolift" -q worker --job "$id" \
      --jobs 1 >/dev/null ;;
    worker2)
      /usr/bin/time -f '%U %S' -o "$work/time.0" taskset -c 0 "$geolift" -q worker --job "$id" \
        --jobs 1 >/dev/null &
      /usr/bin/time -f '%U %S' -o "$work/time.1" taskset -c 1 "$geolift" -q worker --job "$id" \
        --jobs 1 >/dev/null &
      wait
      ;;
  esac
  t1=$EPOCHREALTIME
  p1=$(pg_cpu_ticks)
  local wal
  wal=$(psql -X -q -A -t "$url" -c "SELECT pg_current_wal_lsn() - '$wal0'::pg_lsn")
  local done
  done=$(find "$out" -mindepth 1 -maxdepth 1 -type d ! -name '.*' | wc -l)
  [ "$done" = "$images" ] || { log "$name: $done of $images image folders"; exit 1; }
  # The files go once counted: four variants of IMAGES 1080p folders would fill a small disk (a
  # full disk fails units, which is what an earlier run of this script measured).
  rm -rf "$out"
  if [ -n "${id:-}" ]; then
    G jobs status "$id" --json >"$work/status.$name.json"
  fi
  echo "$name $(secs "$t0" "$t1") $(cpu_of "$work"/time.*) $(awk -v a="$p0" -v b="$p1" -v t="$tick" 'BEGIN {printf "%.2f", (b - a) / t}') $wal" |
    tee -a "$work/trials.txt" >&2
}

# --- 1-3. the runs, interleaved --------------------------------------------------------------------
variants=(context1 context2 worker1 worker2)
run_interleaved_trials "${variants[@]}"
rm -rf "$work"/out.*

median() { sort -g | awk '{a[NR]=$1} END {if (NR % 2) print a[(NR+1)/2]; else printf "%.3f\n", (a[NR/2]+a[NR/2+1])/2}'; }
col() { awk -v n="$1" -v c="$2" '$1 == n {print $c}' "$work/trials.txt" | median; }
{
  echo
  echo "$images posed ${width} x ${height} images, --outputs depth,labels, median of $trials; $(nproc) cores"
  echo "| run | wall s | images/s | speed-up vs 1 worker | geolift CPU s | postgres CPU s | postgres share of CPU | ms per image per core | WAL bytes per image |"
  echo "|---|---|---|---|---|---|---|---|---|"
  w1=$(col worker1 2)
  for v in "${variants[@]}"; do
    case $v in
      context1) name='`taskset -c 0 geolift context --all --jobs 1`'; cores=1 ;;
      context2) name='`geolift context --all --jobs 2`'; cores=2 ;;
      worker1) name='1 worker: `taskset -c 0 geolift worker --job ID --jobs 1`'; cores=1 ;;
      worker2) name='2 workers: `taskset -c 0|1 geolift worker --job ID --jobs 1` each'; cores=2 ;;
    esac
    awk -v n="$images" -v w="$(col "$v" 2)" -v g="$(col "$v" 3)" -v p="$(col "$v" 4)" -v w1="$w1" \
      -v c="$cores" -v name="$name" -v wal="$(col "$v" 5)" \
      'BEGIN {printf "| %s | %.2f | %.1f | %.2fx | %.2f | %.2f | %.1f%% | %.2f | %.0f |\n", name, w, n / w, w1 / w, g, p, 100 * p / (g + p), 1000 * w * c / n, wal / n}'
  done
  echo "(trials: name wall_s geolift_cpu_s postgres_cpu_s wal_bytes)"
  cat "$work/trials.txt"
  echo
  echo "Tables after the runs (the job tables hold $((2 * trials)) jobs of $images units):"
  psql -X -q -c ANALYZE "$url" >/dev/null
  psql -X -q -A -F ' | ' "$url" -c "
    SELECT c.relname, c.reltuples::bigint AS rows, pg_total_relation_size(c.oid) AS bytes,
           pg_indexes_size(c.oid) AS index_bytes
      FROM pg_class c JOIN pg_namespace n ON n.oid = c.relnamespace
     WHERE n.nspname = 'geolift' AND c.relkind IN ('r', 'p')
     ORDER BY pg_total_relation_size(c.oid) DESC LIMIT 20"
  echo "Per job (2 workers or 1): the span from the first claim to the last completion, and the units' own seconds:"
  psql -X -q -A -F ' | ' "$url" -c "
    SELECT job_id, count(*) AS units, count(DISTINCT worker) AS workers,
           round(extract(epoch FROM max(finished_at) - min(claimed_at))::numeric, 3) AS span_s,
           round(sum(seconds)::numeric, 3) AS unit_s
      FROM job_units GROUP BY job_id ORDER BY job_id"
  echo "WAL written since the cluster started: $(psql -X -q -A -t "$url" -c "SELECT pg_size_pretty(pg_current_wal_lsn() - '0/0'::pg_lsn)")"
  echo "max_connections: $(psql -X -q -A -t "$url" -c 'SHOW max_connections')"
} | tee "$work/result.txt"
