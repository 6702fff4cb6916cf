#!/usr/bin/env bash
# Installs the dependencies (scripts/install-deps.sh), configures and builds geolift into build/.
# The CLI lands at build/bin/geolift. Safe to run again (incremental).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
build_type="${GEOLIFT_BUILD_TYPE:-RelWithDebInfo}"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE="$build_type" >/dev/null
cmake --build build --parallel "$(nproc)"
