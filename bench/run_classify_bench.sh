#!/usr/bin/env bash
# Classification benchmark (issue 12): `geolift classify NAME --reclassify --json` on the two AHN3
# crops of Delft (640,510 and 208,432 points, EPSG:7415) with the BGT map, on one embedded
# PostGIS server. Each cloud is ingested once into its own database; every trial reclassifies it
# (the same work each time: the source's classes stay in source_classification). Prints, per cloud,
# the median of TRIALS of: the filter's points per second (classify's own "filter_s", the
# computation without the database), the whole command's wall time and points per second (process
# start, load, filter, store, commit) with its load / filter / store parts as classify reports
# them, and the agreement with AHN3's ground / non-ground classes.
# Usage:
#   bench/run_classify_bench.sh [TRIALS]        (default 5)
# Needs a built tree (geolift, geolift-full) and ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
trials="${1:-5}"
geolift="$PWD/build/bin/geolift"
data="${GEOLIFT_SHARED_DATA:-$PWD/../shared/data}"
[ -d "$data" ] || data=/work/shared/data
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-classify-bench.XXXXXX)}"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB

server_url=$("$geolift" db url)
admin_url="${server_url/@\/geolift?/@/postgres?}"
db_url() { echo "${server_url/@\/geolift?/@/$1?}"; }
psql_admin() { psql "$admin_url" -XqAt -v ON_ERROR_STOP=1 "$@"; }
now() { date +%s.%N; }
median() { sort -g | awk '{a[NR]=$1} END {if (NR % 2) print a[(NR+1)/2]; else print (a[NR/2]+a[NR/2+1])/2}'; }

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "commit: $(git rev-parse --short HEAD), date: $(date -u +%Y-%m-%dT%H:%MZ)"
printf '%-16s %9s %12s %8s %8s %8s %10s %13s %10s\n' cloud points filter_Mpt/s load_s filter_s store_s command_s command_Mpt/s agreement
for k in 1 2; do
  db="classify_bench_$k"
  psql_admin -c "DROP DATABASE IF EXISTS \"$db\" WITH (FORCE)" -c "CREATE DATABASE \"$db\""
  url=$(db_url "$db")
  "$geolift" --db "$url" -q ingest gis "$data"/delft/bgt_sqlite/*.sqlite >/dev/null
  "$geolift" --db "$url" -q ingest sfm "$data/delft/ahn3_las/ahn3_cropped_$k.las" --name ahn3 \
    --crs EPSG:7415 >/dev/null
  filter_rates=() command_s=() command_rates=() load_s=() filter_s=() store_s=()
  for ((i = 0; i < trials; i++)); do
    sync
    t0=$(now)
    json=$("$geolift" --db "$url" -q classify ahn3 --reclassify --json)
    t1=$(now)
    points=$(jq .points <<<"$json")
    agreement=$(jq .agreement_with_source <<<"$json")
    filter_rates+=("$(jq '.points / .timings.filter_s / 1e6' <<<"$json")")
    load_s+=("$(jq .timings.load_s <<<"$json")")
    filter_s+=("$(jq .timings.filter_s <<<"$json")")
    store_s+=("$(jq .timings.store_s <<<"$json")")
    s=$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f", b - a}')
    command_s+=("$s")
    command_rates+=("$(awk -v n="$points" -v s="$s" 'BEGIN {printf "%.3f", n / s / 1e6}')")
  done
  med() { printf '%s\n' "$@" | median; }
  printf '%-16s %9d %12.2f %8.3f %8.3f %8.3f %10.3f %13.2f %10.4f\n' "ahn3_cropped_$k" "$points" \
    "$(med "${filter_rates[@]}")" "$(med "${load_s[@]}")" "$(med "${filter_s[@]}")" \
    "$(med "${store_s[@]}")" "$(printf '%s\n' "${command_s[@]}" | median)" \
    "$(printf '%s\n' "${command_rates[@]}" | median)" "$agreement"
  psql_admin -c "DROP DATABASE IF EXISTS \"$db\" WITH (FORCE)"
done
"$geolift" db stop >/dev/null 2>&1 || true
