#!/usr/bin/env bash
# OGC API - Features throughput of `geolift serve`: wrk against
# `GET /collections/features/items?bbox=<100 m square in lon/lat>&limit=10` on the Delft BGT map
# (12 layers, 582 footprints), lifted, in a fresh embedded cluster. Two loads: one square asked
# again and again (the bench of the target), and SQUARES random squares whose centres lie in the
# map's extent (wrk picks one per request). Also the time of one request (curl, new connection,
# median of 21) and the CPU the server and its database backends spend per request.
# Usage: bench/run_serve_ogc_bench.sh [SECONDS] [SQUARES]   (default 10 s, 200 squares)
# Needs a built tree (build/bin/geolift), wrk, curl, psql; ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-10}"
squares="${2:-200}"
geolift="$PWD/build/bin/geolift"
data="${GEOLIFT_SHARED_DATA:-$PWD/../shared/data}"
[ -d "$data" ] || data=/work/shared/data
work="$(mktemp -d /tmp/geolift-serve-bench.XXXXXX)"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB
server_pid=""
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
  "$geolift" db stop >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
"$geolift" -q init --crs EPSG:28992 >/dev/null
"$geolift" -q ingest gis "$data"/delft/bgt_sqlite/*.sqlite >/dev/null
"$geolift" -q lift >/dev/null
url=$("$geolift" db url)
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); load: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "commit: $(git rev-parse --short HEAD), date: $(date -u +%Y-%m-%dT%H:%MZ), features: $(psql "$url" -XAtc 'SELECT count(*) FROM geolift.features')"

"$geolift" serve --port 0 >"$work/serve.out" 2>"$work/serve.err" &
server_pid=$!
for _ in $(seq 100); do grep -q listening "$work/serve.out" 2>/dev/null && break; sleep 0.1; done
port=$(grep -o '127.0.0.1:[0-9]*' "$work/serve.out" | cut -d: -f2)
base="http://127.0.0.1:$port/collections/features/items"

# 100 m squares in RD, as lon/lat boxes (the extent of their corners), by PostGIS.
lonlat_boxes() {  # SQL yielding (x, y) centres -> "minlon,minlat,maxlon,maxlat" lines
  psql "$url" -XAt -c "SELECT concat_ws(',', ST_XMin(b), ST_YMin(b), ST_XMax(b), ST_YMax(b)) FROM
    (SELECT Box2D(ST_Transform(ST_MakeEnvelope(x - 50, y - 50, x + 50, y + 50, 28992), 4326)) AS b
     FROM ($1) c) q"
}
fixed=$(lonlat_boxes "SELECT 84880.0 AS x, 447590.0 AS y")
lonlat_boxes "WITH e AS (SELECT ST_Extent(geom) AS b FROM geolift.features)
  SELECT ST_XMin(b) + random() * (ST_XMax(b) - ST_XMin(b)) AS x,
         ST_YMin(b) + random() * (ST_YMax(b) - ST_YMin(b)) AS y FROM e, generate_series(1, $squares)" \
  >"$work/boxes.txt"
{
  echo "boxes = {"
  sed 's/.*/"&",/' "$work/boxes.txt"
  echo "}"
  echo 'request = function()'
  echo '  return wrk.format("GET", "/collections/features/items?limit=10&bbox=" .. boxes[math.random(#boxes)])'
  echo 'end'
} >"$work/random.lua"
curl -s "$base?limit=10&bbox=$fixed" >/dev/null  # the first request opens a connection
echo "fixed square: $fixed, $(curl -s "$base?limit=10&bbox=$fixed" | grep -o '"numberMatched":[0-9]*'), $(curl -s "$base?limit=10&bbox=$fixed" | wc -c) bytes"

one=$(for _ in $(seq 21); do curl -s -o /dev/null -w '%{time_total}\n' "$base?limit=10&bbox=$fixed"; done | sort -n | sed -n 11p)
echo "one request (curl, new connection): median $(echo "$one * 1000" | bc) ms"

ticks() { local t=0 p; for p in "$@"; do t=$((t + $(awk '{print $14 + $15}' "/proc/$p/stat"))); done; echo "$t"; }
run() {  # name, wrk arguments...
  local name="$1"; shift
  local backends
  wrk -t2 -c8 -d2s "$@" >/dev/null  # warm: the connections open, the statements are prepared
  backends=$(psql "$url" -XAtc "SELECT pid FROM pg_stat_activity WHERE backend_type = 'client backend' AND pid <> pg_backend_pid() AND usename IS NOT NULL")
  local s0 b0 s1 b1 out requests
  s0=$(ticks "$server_pid"); b0=$(ticks $backends)
  out=$(wrk -t2 -c8 -d"${seconds}s" --latency "$@")
  s1=$(ticks "$server_pid"); b1=$(ticks $backends)
  requests=$(echo "$out" | sed -n 's/^ *\([0-9]*\) requests in.*/\1/p')
  local hz; hz=$(getconf CLK_TCK)
  echo "$name: $(echo "$out" | grep 'Requests/sec' | xargs), latency $(echo "$out" | grep -E '^ +50%' | xargs) $(echo "$out" | grep -E '^ +99%' | xargs); cpu per request: serve $(echo "scale=3; ($s1 - $s0) * 1000 / $hz / $requests" | bc) ms, postgres $(echo "scale=3; ($b1 - $b0) * 1000 / $hz / $requests" | bc) ms"
}
run "wrk fixed square " "$base?limit=10&bbox=$fixed"
run "wrk random squares" -s "$work/random.lua" "http://127.0.0.1:$port"
