#!/usr/bin/env bash
# Side by side: `geolift lift` of one project by several geolift binaries (builds of two commits),
# each restarting the embedded server before its trials (a change to the server's start options is
# part of what is compared), interleaved round by round; prints each binary's median wall clock.
#
# Usage: bench/compare_lift_binaries.sh GEOLIFT_HOME ROUNDS BIN [BIN ...]
#   GEOLIFT_HOME  an embedded cluster that holds the project, e.g. made by
#                   GEOLIFT_HOME=/tmp/cw geolift init --crs EPSG:28992
#                   GEOLIFT_HOME=/tmp/cw geolift ingest gis ../shared/data/tudcampus/tudcampus.geojson --label building
#   ROUNDS        rounds; each runs every binary: a server restart, one warm-up lift, 3 timed lifts
# The binaries must share the schema version (the project is migrated by the newest otherwise).
set -euo pipefail
[ $# -ge 3 ] || { sed -n '2,12p' "$0" >&2; exit 2; }
export GEOLIFT_HOME=$1
rounds=$2
shift 2
declare -A walls
for _ in $(seq "$rounds"); do
  for b in "$@"; do
    "$b" -q db stop >/dev/null
    "$b" -q db start >/dev/null
    "$b" -q lift >/dev/null
    for _ in 1 2 3; do
      start=$(date +%s.%N)
      "$b" -q lift >/dev/null
      end=$(date +%s.%N)
      walls[$b]+="$(printf "%.3f" "$(echo "$end - $start" | bc)") "
    done
  done
done
for b in "$@"; do
  # shellcheck disable=SC2086
  median=$(printf '%s\n' ${walls[$b]} | sort -n | awk '{a[NR] = $1} END {print a[int((NR + 1) / 2)]}')
  echo "$b: median ${median} s over $((rounds * 3)) lifts: ${walls[$b]}"
done
