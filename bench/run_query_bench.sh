#!/usr/bin/env bash
# Region query benchmark (issue 14): `geolift.features_in` of 100 m squares on the TU Delft campus
# x100 (152,900 footprints: 100 shifted copies on a 10-column grid, as bench/run_lift_bench.sh
# makes them), beside the same question written by hand (`features && box AND ST_Intersects`), in
# one server session: each query timed inside the server (clock_timestamp around the query, so no
# client round trip), over SQUARES random squares whose centres lie inside the copies' extent,
# then the median and the 90th percentile of each. Also the whole `geolift query region` command
# (process start, connection, query, printing) for one square, median of 5.
# Usage: bench/run_query_bench.sh [SQUARES]     (default 200)
# Needs a built tree (build/bin/geolift), ogr2ogr with SpatiaLite, psql; ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
squares="${1:-200}"
geolift="$PWD/build/bin/geolift"
data="${GEOLIFT_SHARED_DATA:-$PWD/../shared/data}"
[ -d "$data" ] || data=/work/shared/data
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-query-bench.XXXXXX)}"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB
campus="$data/tudcampus/tudcampus.geojson"
layer=$(ogrinfo -so -q "$campus" | sed -n 's/^1: \([^ ]*\).*/\1/p')
gpkg="$work/tudcampus_x100.gpkg"
[ -f "$gpkg" ] || ogr2ogr -f GPKG "$gpkg" "$campus" -dialect sqlite -nln tudcampus_x100 \
  -nlt MULTIPOLYGON -sql "WITH RECURSIVE k(i) AS (SELECT 0 UNION ALL SELECT i + 1 FROM k WHERE i < 99)
    SELECT ST_Translate(f.geometry, (k.i % 10) * 1500.0, (k.i / 10) * 1800.0, 0) AS geometry
    FROM \"$layer\" f, k"
url=$("$geolift" db url)
"$geolift" -q init --crs EPSG:28992 >/dev/null
"$geolift" -q ingest gis "$gpkg" --label building >/dev/null
features=$(psql "$url" -XAtc "SELECT count(*) FROM geolift.features")
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "commit: $(git rev-parse --short HEAD), date: $(date -u +%Y-%m-%dT%H:%MZ), features: $features"
psql "$url" -XAt -v ON_ERROR_STOP=1 -v squares="$squares" <<'SQL'
ANALYZE geolift.features;
CREATE TEMP TABLE squares AS
  WITH e AS (SELECT ST_Extent(geom) AS b FROM geolift.features)
  SELECT k, ST_MakeEnvelope(x - 50, y - 50, x + 50, y + 50, 28992) AS box
  FROM e, LATERAL (SELECT k, ST_XMin(b) + random() * (ST_XMax(b) - ST_XMin(b)) AS x,
                          ST_YMin(b) + random() * (ST_YMax(b) - ST_YMin(b)) AS y
                   FROM generate_series(1, :squares) k) s;
CREATE TEMP TABLE timings (how text, k int, ms double precision, n int);
DO $$
DECLARE
  s record; t0 timestamptz; n int;
BEGIN
  FOR s IN SELECT * FROM squares LOOP
    t0 := clock_timestamp();
    SELECT count(*) INTO n FROM geolift.features_in(s.box);
    INSERT INTO timings VALUES ('features_in', s.k, 1000 * extract(epoch FROM clock_timestamp() - t0), n);
    t0 := clock_timestamp();
    SELECT count(*) INTO n FROM geolift.features f WHERE f.geom && s.box AND ST_Intersects(f.geom, s.box);
    INSERT INTO timings VALUES ('by hand', s.k, 1000 * extract(epoch FROM clock_timestamp() - t0), n);
  END LOOP;
END $$;
SELECT format('%-12s squares %s, features per square: median %s, max %s; ms: median %s, p90 %s',
              how, count(*), percentile_disc(0.5) WITHIN GROUP (ORDER BY n), max(n),
              round(percentile_cont(0.5) WITHIN GROUP (ORDER BY ms)::numeric, 3),
              round(percentile_cont(0.9) WITHIN GROUP (ORDER BY ms)::numeric, 3))
FROM timings GROUP BY how ORDER BY how DESC;
SELECT 'same answers: ' || bool_and(a.n = b.n) FROM timings a JOIN timings b USING (k)
WHERE a.how = 'features_in' AND b.how = 'by hand';
SQL
box=$(psql "$url" -XAtc "SELECT concat_ws(',', ST_XMin(b) + 600, ST_YMin(b) + 800, ST_XMin(b) + 700, ST_YMin(b) + 900) FROM (SELECT ST_Extent(geom) AS b FROM geolift.features) e")
runs=()
for i in 1 2 3 4 5; do
  t0=$(date +%s.%N)
  "$geolift" query region --bbox "$box" --format csv >/dev/null
  t1=$(date +%s.%N)
  runs+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN {printf "%.3f", (b - a) * 1000}')")
done
echo "geolift query region --bbox $box --format csv: ms median $(printf '%s\n' "${runs[@]}" | sort -g | sed -n 3p) (whole command)"
"$geolift" db stop >/dev/null 2>&1 || true
