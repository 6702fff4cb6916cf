#!/usr/bin/env bash
# geolift serve benchmark, on a fresh embedded PostGIS in its own GEOLIFT_HOME, over loopback:
#   0. the lifted Delft model (the 12 BGT layers, both AHN3 clouds, geolift lift), as
#      bench/run_render_bench.sh makes it;
#   1. a street camera at eye height (640 x 480, f = 500 px) placed on the pavement nearest the
#      map's centre, turned to the heading (of 8) that sees the most building pixels;
#   2. POST /render?maps=depth,labels of that camera with wrk (-t2 -c8, BENCH_DURATION each,
#      BENCH_RUNS runs, the median run by req/s; p50 and p99 latency from wrk's histogram),
#      beside the same work by the CLI: `geolift render CAMERA --out DIR --outputs depth,labels`,
#      BENCH_CALLS calls in a row, the median per call (process start, schema check, model load,
#      BVH, rays, files);
#   3. region queries, GET /collections/features/items?bbox=<100 m square>&limit=10 (bbox-crs the
#      project's) over BENCH_SQUARES random squares inside the map (wrk cycles through them),
#      beside psql -c
#      "SELECT id, label, GeoJSON FROM geolift.features_in(square) JOIN features LIMIT 10" per
#      square (the whole psql command)
#      and the same query timed inside one session; 'skipped: no OGC route' while the server has
#      no such route.
# Usage: bench/run_serve_bench.sh [BUILD_DIR]     (default build)
#   BENCH_RUNS=3 BENCH_DURATION=5s BENCH_CALLS=20 BENCH_SQUARES=200
#   BENCH_WORK=DIR (default a new /tmp/bench-serve.XXXXXX, removed at the end unless BENCH_KEEP=1)
# Needs wrk, curl, psql, python3; ../shared/data/delft.
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
geolift=$(realpath "$build/bin/geolift")
[ -x "$geolift" ] || { echo "build $build first (geolift)" >&2; exit 2; }
runs="${BENCH_RUNS:-3}"
duration="${BENCH_DURATION:-5s}"
calls="${BENCH_CALLS:-20}"
squares="${BENCH_SQUARES:-200}"
source bench/bench_lib.sh
bench_workspace bench-serve
server_pid=
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null || true
  if [ -d "$GEOLIFT_HOME/pgdata" ]; then "$geolift" -q db stop >/dev/null 2>&1 || true; fi
  [ -z "${BENCH_KEEP:-}" ] && rm -rf "$work"
  return 0
}
trap cleanup EXIT
median() { sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }

# --- 0. the lifted Delft model ------------------------------------------------------------------
lift_delft_model full
triangles=$(python3 -c "import json, sys; print(json.load(open(sys.argv[1]))['triangles'])" "$work/lift.json")

# --- the server ----------------------------------------------------------------------------------
"$geolift" serve --port 0 >"$work/serve.out" 2>"$work/serve.log" &
server_pid=$!
for _ in $(seq 200); do
  port=$(sed -n 's/.*listening on http:\/\/127.0.0.1:\([0-9]*\)\/.*/\1/p' "$work/serve.out")
  [ -n "$port" ] && break
  sleep 0.1
done
[ -n "$port" ] || { cat "$work/serve.log" >&2; exit 1; }
base="http://127.0.0.1:$port"

# --- 1. the camera -----------------------------------------------------------------------------
# Candidates: a point on each of the 12 pavement features nearest the map's centre, 1.6 m above
# the surface there; 8 level headings each (x_cam right, y_cam down, z_cam forward), rendered by
# the server. The one kept sees the most building pixels with at least 15% sky and a median depth
# of 10 m or more: a street view, not a wall in front of the lens.
psql "$url" -XAtF ' ' >"$work/candidates.txt" -c "
  WITH e AS (SELECT ST_Extent(geom) AS b FROM geolift.features),
       c AS (SELECT ST_SetSRID(ST_MakePoint((ST_XMin(b) + ST_XMax(b)) / 2,
                                            (ST_YMin(b) + ST_YMax(b)) / 2), 28992) AS p FROM e),
       q AS (SELECT ST_PointOnSurface(f.geom) AS p FROM c, geolift.features_named f
             WHERE f.label = 'pavement' ORDER BY f.geom <-> c.p LIMIT 12)
  SELECT ST_X(q.p), ST_Y(q.p), s.height_m + 1.6 FROM q, geolift.surface_at(ST_X(q.p), ST_Y(q.p)) s"
labels_json=$(psql "$url" -XAtc "SELECT json_object_agg(name, id) FROM geolift.labels")
camera="$work/camera.json"
python3 - "$base" "$work/candidates.txt" "$labels_json" "$camera" <<'PY' >&2
import io, json, math, struct, sys, urllib.request, zipfile
base, candidates, labels, out = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4]

def camera(cx, cy, cz, heading):
    h = math.radians(heading)
    r = [[math.cos(h), -math.sin(h), 0.0], [0.0, 0.0, -1.0], [math.sin(h), math.cos(h), 0.0]]
    # The rotation's quaternion [w, x, y, z] from its largest component (Shepperd's method).
    squares = [1 + r[0][0] + r[1][1] + r[2][2], 1 + r[0][0] - r[1][1] - r[2][2],
               1 - r[0][0] + r[1][1] - r[2][2], 1 - r[0][0] - r[1][1] + r[2][2]]
    k = squares.index(max(squares))
    s = math.sqrt(squares[k]) / 2
    off = {(0, 1): r[2][1] - r[1][2], (0, 2): r[0][2] - r[2][0], (0, 3): r[1][0] - r[0][1],
           (1, 2): r[0][1] + r[1][0], (1, 3): r[0][2] + r[2][0], (2, 3): r[1][2] + r[2][1]}
    q = [s if i == k else off[(min(i, k), max(i, k))] / (4 * s) for i in range(4)]
    c = [cx, cy, cz]
    t = [-sum(r[i][j] * c[j] for j in range(3)) for i in range(3)]
    return {"name": "street", "width": 640, "height": 480, "model": "PINHOLE",
            "params": [500, 500, 320, 240], "qvec": q, "tvec": t, "crs": "EPSG:28992"}

def npy(data):  # the elements of an .npy file of version 1 (what the server writes)
    n = struct.unpack("<H", data[8:10])[0]
    return data[10 + n:]

best = None
for line in open(candidates):
    cx, cy, cz = (float(v) for v in line.split())
    for heading in range(0, 360, 45):
        cam = camera(cx, cy, cz, heading)
        req = urllib.request.Request(base + "/render?maps=depth,labels", json.dumps(cam).encode(),
                                     {"Content-Type": "application/json"})
        z = zipfile.ZipFile(io.BytesIO(urllib.request.urlopen(req).read()))
        ids = npy(z.read("labels.npy"))
        depth = npy(z.read("depth.npy"))
        d = sorted(v for v in struct.unpack(f"<{len(depth) // 4}f", depth) if v == v)
        building = ids.count(bytes([labels["building"]])) / len(ids)
        sky = ids.count(bytes([labels["sky"]])) / len(ids)
        median = d[len(d) // 2] if d else 0
        if sky >= 0.15 and median >= 10 and (best is None or building > best[0]):
            best = (building, sky, median, cx, cy, cz, heading, cam)
if best is None or best[0] < 0.05:
    sys.exit("no candidate camera sees enough buildings")
json.dump(best[7], open(out, "w"))
print(f"camera at ({best[3]:.1f}, {best[4]:.1f}, {best[5]:.2f}), heading {best[6]}: "
      f"{best[0]:.1%} buildings, {best[1]:.1%} sky, median depth {best[2]:.1f} m")
PY
status=$(curl -s -o "$work/check.npz" -w '%{http_code}' -X POST --data-binary @"$camera" \
  -H 'Content-Type: application/json' "$base/render?maps=depth,labels")
[ "$status" = 200 ] || { echo "POST /render answered $status" >&2; exit 1; }

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "commit: $(git rev-parse --short HEAD), date: $(date -u +%Y-%m-%dT%H:%MZ), model: $triangles triangles"

# The server's CPU time so far (user + system), in clock ticks.
server_ticks() { awk '{print $14 + $15}' "/proc/$server_pid/stat"; }
ticks_per_s=$(getconf CLK_TCK)
# wrk RUNS times with `script`; prints the median run (by req/s):
# "req_s p50_ms p99_ms failed cpu_ms_per_request". The Lua done() hook prints each run's
# requests/s, latency percentiles, failures (non-2xx and socket errors) and request count; the
# server's CPU time over the run is read from /proc (what the answers cost, whatever else runs).
wrk_runs() {
  local script=$1 path=$2
  for _ in $(seq "$runs"); do
    local t0
    t0=$(server_ticks)
    wrk -t2 -c8 -d"$duration" --latency -s "$script" "$base$path" >"$work/wrk.txt"
    read -r rps p50 p99 bad n < <(grep '^RESULT' "$work/wrk.txt" | cut -d' ' -f2-)
    awk -v r="$rps" -v a="$p50" -v b="$p99" -v f="$bad" -v n="$n" -v t="$(($(server_ticks) - t0))" \
      -v hz="$ticks_per_s" 'BEGIN {printf "%s %s %s %s %.2f\n", r, a, b, f, t * 1000 / hz / n}'
  done | sort -g | awk -v n="$runs" 'NR == int((n + 1) / 2)'
}
wrk_done='
function done(summary, latency, requests)
  local seconds = summary.duration / 1e6
  local bad = summary.errors.status + summary.errors.connect + summary.errors.read +
              summary.errors.write + summary.errors.timeout
  io.write(string.format("RESULT %.1f %.2f %.2f %d %d\n", summary.requests / seconds,
                         latency:percentile(50) / 1000, latency:percentile(99) / 1000, bad,
                         summary.requests))
end'

# --- 2. POST /render against the CLI -------------------------------------------------------------
{
  echo 'wrk.method = "POST"'
  echo 'wrk.headers["Content-Type"] = "application/json"'
  echo "wrk.body = [==[$(cat "$camera")]==]"
  echo "$wrk_done"
} >"$work/render.lua"
log "POST /render: wrk -t2 -c8 -d$duration, $runs runs"
read -r render_rps render_p50 render_p99 render_bad render_cpu < <(wrk_runs "$work/render.lua" "/render?maps=depth,labels")
log "geolift render: $calls calls"
for _ in $(seq "$calls"); do
  /usr/bin/time -f '%e %U %S' -o "$work/time.txt" \
    "$geolift" -q render "$camera" --out "$work/cli" --outputs depth,labels >/dev/null
  awk '{printf "%.2f %.2f\n", $1 * 1000, ($2 + $3) * 1000}' "$work/time.txt"
done >"$work/cli_ms.txt"
cli_ms=$(cut -d' ' -f1 "$work/cli_ms.txt" | median)
cli_cpu=$(cut -d' ' -f2 "$work/cli_ms.txt" | median)
echo
echo "| what | req/s (median of $runs) | p50 | p99 | failed | wall per call | CPU per call |"
echo "|---|---|---|---|---|---|---|"
echo "| POST /render?maps=depth,labels, 640 x 480, wrk -t2 -c8 -d$duration | $render_rps | $render_p50 ms | $render_p99 ms | $render_bad | $(awk -v r="$render_rps" 'BEGIN {printf "%.1f", 1000 / r}') ms (1 / rate) | $render_cpu ms |"
echo "| geolift render CAMERA --out DIR --outputs depth,labels, $calls calls in a row | $(awk -v m="$cli_ms" 'BEGIN {printf "%.1f", 1000 / m}') | | | | $cli_ms ms (median) | $cli_cpu ms (median) |"
echo
echo "server / CLI, requests per second: $(awk -v r="$render_rps" -v m="$cli_ms" 'BEGIN {printf "%.1f", r * m / 1000}')x"
# What the server got of the machine, and what its CPU per request allows on all of it.
awk -v r="$render_rps" -v c="$render_cpu" -v n="$(nproc)" 'BEGIN {
  printf "the server used %.2f of the %d cores during the runs; at %s ms of CPU per request all %d would serve %.0f req/s\n",
         r * c / 1000, n, c, n, n * 1000 / c }'
echo "targets: >= 60 req/s ($(awk -v r="$render_rps" 'BEGIN {print (r >= 60) ? "met" : "missed"}')), p99 < 100 ms ($(awk -v p="$render_p99" 'BEGIN {print (p < 100) ? "met" : "missed"}'))"

# --- 3. region queries ----------------------------------------------------------------------------
psql "$url" -XAtF ' ' -v squares="$squares" >"$work/squares.txt" <<'SQL'
SELECT setseed(0.5);
WITH e AS (SELECT ST_Extent(geom) AS b FROM geolift.features)
SELECT x - 50, y - 50, x + 50, y + 50
FROM e, LATERAL (SELECT k, ST_XMin(b) + 50 + random() * (ST_XMax(b) - ST_XMin(b) - 100) AS x,
                        ST_YMin(b) + 50 + random() * (ST_YMax(b) - ST_YMin(b) - 100) AS y
                 FROM generate_series(1, :squares) k) s ORDER BY k;
SQL
sed -i '/^$/d' "$work/squares.txt"
first=$(head -1 "$work/squares.txt" | tr ' ' ',')
# The squares are in the project CRS; OGC API's bbox is CRS84 unless bbox-crs says otherwise.
bbox_crs=http://www.opengis.net/def/crs/EPSG/0/28992
status=$(curl -s -o /dev/null -w '%{http_code}' \
  "$base/collections/features/items?bbox-crs=$bbox_crs&bbox=$first&limit=10")
echo
if [ "$status" = 404 ]; then
  echo "region queries: skipped: no OGC route (GET /collections/features/items answered 404)"
  exit 0
fi
[ "$status" = 200 ] || { echo "GET /collections/features/items answered $status" >&2; exit 1; }
{
  echo 'local boxes = {'
  while read -r a b c d; do echo "  \"$a,$b,$c,$d\","; done <"$work/squares.txt"
  echo '}'
  echo "local crs = \"$bbox_crs\""
  echo 'local i = 0'
  echo 'request = function()'
  echo '  i = i % #boxes + 1'
  echo '  return wrk.format("GET", "/collections/features/items?limit=10&bbox-crs=" .. crs .. "&bbox=" .. boxes[i])'
  echo 'end'
  echo "$wrk_done"
} >"$work/items.lua"
log "GET /collections/features/items: wrk -t2 -c8 -d$duration, $runs runs"
read -r items_rps items_p50 items_p99 items_bad items_cpu < <(wrk_runs "$work/items.lua" "/")
log "psql: $squares squares"
select_sql() {
  echo "SELECT i.feature_id, i.label, ST_AsGeoJSON(f.geom) FROM geolift.features_in(ST_MakeEnvelope($1, $2, $3, $4, 28992)) i JOIN geolift.features f ON f.id = i.feature_id ORDER BY i.feature_id LIMIT 10"
}
while read -r a b c d; do
  t0=$(date +%s.%N)
  psql "$url" -XAtc "$(select_sql "$a" "$b" "$c" "$d")" >/dev/null
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f\n", (b - a) * 1000}'
done <"$work/squares.txt" >"$work/psql_ms.txt"
psql_ms=$(median <"$work/psql_ms.txt")
# The same queries inside one session: the database's own time, no process or connection.
{
  echo '\timing on'
  while read -r a b c d; do echo "$(select_sql "$a" "$b" "$c" "$d");"; done <"$work/squares.txt"
} | psql "$url" -XAq -o /dev/null 2>&1 | sed -n 's/^Time: \([0-9.]*\) ms.*/\1/p' >"$work/session_ms.txt"
session_ms=$(median <"$work/session_ms.txt")
echo "| what | req/s (median of $runs) | p50 | p99 | failed | per query | server CPU per query |"
echo "|---|---|---|---|---|---|---|"
echo "| GET /collections/features/items?bbox=<100 m square>&limit=10, wrk -t2 -c8 -d$duration, $squares squares | $items_rps | $items_p50 ms | $items_p99 ms | $items_bad | $(awk -v r="$items_rps" 'BEGIN {printf "%.2f", 1000 / r}') ms (1 / rate) | $items_cpu ms (geolift serve; PostgreSQL not counted) |"
echo "| psql -c \"SELECT feature_id, label, ST_AsGeoJSON(geom) FROM features_in(square) JOIN features ... LIMIT 10\", one process per square | | | | | $psql_ms ms (median) | |"
echo "| the same SELECT in one psql session (\\timing) | | | | | $session_ms ms (median) | |"
echo
echo "server req/s against one psql per query: $(awk -v r="$items_rps" -v m="$psql_ms" 'BEGIN {printf "%.1f", r * m / 1000}')x"
