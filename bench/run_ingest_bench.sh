#!/usr/bin/env bash
# Ingest benchmark, side by side in one run on one PostGIS server:
#   layers: all 12 Delft BGT layers and tudcampus.geojson, geolift vs ogr2ogr -f PostgreSQL (PG_USE_COPY=YES)
#   points: 1M and 10M synthetic points, geolift (PLY) vs psql \copy of the same points as CSV and binary
# Every trial gets a fresh database prepared outside the timing (schema applied for geolift, the
# PostGIS extension for the others). Reports medians. Usage:
#   bench/run_ingest_bench.sh [TRIALS]        (default 5; 3 for the 10M-point runs)
# Needs a built tree (scripts/build.sh) and ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
trials="${1:-5}"
geolift="$PWD/build/bin/geolift"
data="${GEOLIFT_SHARED_DATA:-$PWD/../shared/data}"
[ -d "$data" ] || data=/work/shared/data
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-bench.XXXXXX)}"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB
cmake --build build --target geolift geolift-bench-points >/dev/null

server_url=$("$geolift" db url)
admin_url="${server_url/@\/geolift?/@/postgres?}"
db_url() { echo "${server_url/@\/geolift?/@/$1?}"; }
psql_admin() { psql "$admin_url" -XqAt -v ON_ERROR_STOP=1 "$@"; }
fresh_db() {  # fresh_db NAME geolift|postgis
  psql_admin -c "DROP DATABASE IF EXISTS \"$1\" WITH (FORCE)" -c "CREATE DATABASE \"$1\""
  if [ "$2" = geolift ]; then
    "$geolift" --db "$(db_url "$1")" -q init --crs EPSG:28992 >/dev/null
  else
    psql "$(db_url "$1")" -XqAt -c "CREATE EXTENSION postgis" -c "CREATE SCHEMA geolift" >/dev/null
  fi
}
now() { date +%s.%N; }
median() { sort -g | awk '{a[NR]=$1} END {if (NR % 2) print a[(NR+1)/2]; else print (a[NR/2]+a[NR/2+1])/2}'; }

bgt=("$data"/delft/bgt_sqlite/*.sqlite)
campus="$data/tudcampus/tudcampus.geojson"

declare -A result
# time_trials N KEY:PREPARE:RUN ... — runs the variants interleaved (trial 1 of each, then trial 2 of
# each, ...) so that drifts of this noisy machine hit them alike; each trial starts after `sync` so
# that no variant pays for another's dirty pages. Stores the median per KEY.
time_trials() {
  local n=$1; shift
  declare -A times
  for ((i = 0; i < n; i++)); do
    for spec in "$@"; do
      IFS=: read -r key prep run <<<"$spec"
      $prep
      sync
      local t0; t0=$(now)
      $run
      local t1; t1=$(now)
      times[$key]+="$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f", b - a}') "
    done
  done
  for spec in "$@"; do
    IFS=: read -r key prep run <<<"$spec"
    result[$key]=$(printf '%s\n' ${times[$key]} | median)
    echo "$key: ${result[$key]} s (median of $n: ${times[$key]})" >&2
  done
}

# --- Layers ----------------------------------------------------------------------------------------
prep_geolift() { fresh_db bench geolift; }
prep_postgis() { fresh_db bench postgis; }
run_geolift_layers() {
  "$geolift" --db "$(db_url bench)" -q ingest gis "${bgt[@]}" >/dev/null
  "$geolift" --db "$(db_url bench)" -q ingest gis "$campus" --label building >/dev/null
}
run_geolift_layers_each() {
  for f in "${bgt[@]}"; do "$geolift" --db "$(db_url bench)" -q ingest gis "$f" >/dev/null; done
  "$geolift" --db "$(db_url bench)" -q ingest gis "$campus" --label building >/dev/null
}
run_ogr2ogr_layers() {
  for f in "${bgt[@]}" "$campus"; do
    PG_USE_COPY=YES ogr2ogr -f PostgreSQL "PG:$(db_url bench)" "$f" -lco SCHEMA=geolift -nlt PROMOTE_TO_MULTI -overwrite -q
  done
}
time_trials "$trials" layers_geolift:prep_geolift:run_geolift_layers \
  layers_geolift_each:prep_geolift:run_geolift_layers_each layers_ogr2ogr:prep_postgis:run_ogr2ogr_layers

# --- Points ----------------------------------------------------------------------------------------
for n in 1000000 10000000; do
  pts="$work/points_$n"
  [ -f "$pts.ply" ] || build/bin/geolift-bench-points "$n" "$pts"
  t=$trials
  [ "$n" -ge 10000000 ] && t=$(( trials < 3 ? trials : 3 ))
  prep_table() {
    fresh_db bench postgis
    psql "$(db_url bench)" -XqAt -c "CREATE TABLE geolift.bench_points (recon_id integer NOT NULL DEFAULT 1, point_id bigint NOT NULL, x double precision NOT NULL, y double precision NOT NULL, z double precision NOT NULL, rgb integer, error real, track_length integer NOT NULL DEFAULT 0, classification smallint, intensity integer)"
  }
  run_geolift_points() { "$geolift" --db "$(db_url bench)" -q ingest sfm "$pts.ply" --name bench >/dev/null; }
  run_psql_csv() { psql "$(db_url bench)" -XqAt -c "\\copy geolift.bench_points (point_id, x, y, z, rgb) FROM '$pts.csv' WITH (FORMAT csv)"; }
  run_psql_bin() { psql "$(db_url bench)" -XqAt -c "\\copy geolift.bench_points (point_id, x, y, z, rgb) FROM '$pts.bin' WITH (FORMAT binary)"; }
  time_trials "$t" "points_${n}_geolift:prep_geolift:run_geolift_points" \
    "points_${n}_psql_csv:prep_table:run_psql_csv" "points_${n}_psql_binary:prep_table:run_psql_bin"
done

"$geolift" db stop >/dev/null

rate() { awk -v n="$1" -v t="${result[$2]}" 'BEGIN {printf "%.2f", n / t / 1e6}'; }
ratio() { awk -v a="${result[$1]}" -v b="${result[$2]}" 'BEGIN {printf "%.2f", b / a}'; }
cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')
cat <<EOT

Machine: $(nproc) cores, $cpu; PostgreSQL $(psql --version | awk '{print $3}'), PostGIS from Debian; date $(date -u +%F).
Command: bench/run_ingest_bench.sh $trials

| job | geolift | peer | peer time | geolift speed-up |
|---|---|---|---|---|
| 12 Delft BGT layers + tudcampus (13 files), one geolift process per command | ${result[layers_geolift]} s | ogr2ogr PG_USE_COPY=YES, one per file | ${result[layers_ogr2ogr]} s | $(ratio layers_geolift layers_ogr2ogr)x |
| the same, one geolift process per file | ${result[layers_geolift_each]} s | ogr2ogr | ${result[layers_ogr2ogr]} s | $(ratio layers_geolift_each layers_ogr2ogr)x |
| 1M points: geolift ingest sfm (PLY) | ${result[points_1000000_geolift]} s = $(rate 1000000 points_1000000_geolift) M/s | psql \\copy CSV / binary | ${result[points_1000000_psql_csv]} s / ${result[points_1000000_psql_binary]} s | $(ratio points_1000000_geolift points_1000000_psql_csv)x / $(ratio points_1000000_geolift points_1000000_psql_binary)x |
| 10M points: geolift ingest sfm (PLY) | ${result[points_10000000_geolift]} s = $(rate 10000000 points_10000000_geolift) M/s | psql \\copy CSV / binary | ${result[points_10000000_psql_csv]} s / ${result[points_10000000_psql_binary]} s | $(ratio points_10000000_geolift points_10000000_psql_csv)x / $(ratio points_10000000_geolift points_10000000_psql_binary)x |
EOT
[ -n "${BENCH_KEEP:-}" ] || rm -rf "$work"
