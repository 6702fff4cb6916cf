#!/usr/bin/env bash
# Command (2): installs what is missing, builds, and runs the whole test suite. The tests start their
# own PostgreSQL + PostGIS server (geolift's embedded cluster under build/test-pg, run as an
# unprivileged user when this runs as root) and stop it at the end. Then fuzzes every parser for
# FUZZ_SECONDS each (scripts/fuzz.sh, default 10; 0 skips it).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
scripts/check-format.sh
(cd build && ctest --output-on-failure --parallel "$(nproc)" --timeout 900 "$@")
if [ "${FUZZ_SECONDS:-10}" != 0 ]; then
  scripts/fuzz.sh
fi
