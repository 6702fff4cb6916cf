#!/usr/bin/env bash
# Point descriptor load benchmark (issue 15): a reconstruction's descriptors as a resection loads
# them (sql::LoadPointDescriptors: the packed blocks of migration 0013), beside the same points
# stored a row per point (point_id, descriptor bytea, images bytea), for 100k and 1M points with
# random descriptors and tracks of 2-8 images (mean 5). Medians of TRIALS loads each, in one
# process; everything is stored in a transaction that is rolled back.
# Usage: bench/run_descriptor_bench.sh [TRIALS]     (default 5)
# Needs a built tree (build/bin/geolift, build/bin/geolift-bench-descriptors).
set -euo pipefail
cd "$(dirname "$0")/.."
trials="${1:-5}"
geolift="$PWD/build/bin/geolift"
work="${BENCH_WORK:-$(mktemp -d /tmp/geolift-descriptor-bench.XXXXXX)}"
export GEOLIFT_HOME="$work/home"
unset GEOLIFT_DB
"$geolift" -q info >/dev/null  # makes the cluster and the schema
url=$("$geolift" db url)
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1 /proc/loadavg)"
echo "commit: $(git rev-parse --short HEAD), date: $(date -u +%Y-%m-%dT%H:%MZ)"
for points in 100000 1000000; do
  build/bin/geolift-bench-descriptors "$url" "$points" "$trials"
done
"$geolift" -q db stop >/dev/null
