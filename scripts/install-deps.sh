#!/usr/bin/env bash
# Installs geolift's build and runtime dependencies from Debian 12 (bookworm) packages, then the
# npm validators the tests use (scripts/install-npm-tools.sh).
# Safe to run again: it asks apt only for what is missing. Needs root (or sudo).
#   scripts/install-deps.sh          # build, run and test
#   scripts/install-deps.sh --fuzz   # also clang and its libFuzzer runtime (scripts/fuzz.sh)
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git ca-certificates acl
  libgdal-dev gdal-bin libgeos-dev libboost-dev
  postgresql-15 postgresql-15-postgis-3 postgresql-client-15 libpq-dev
  libgeographiclib-dev libcgal-dev libeigen3-dev libopencv-dev libopengv-dev libembree-dev libtbb-dev
  libcli11-dev nlohmann-json3-dev libyaml-cpp-dev libspdlog-dev libfmt-dev libxxhash-dev libzip-dev
  libgtest-dev libgmock-dev googletest python3-numpy python3-pil python3-yaml colmap
  libcpp-httplib-dev wrk curl jq libsqlite3-dev
  slurm-wlm munge  # the Slurm tests (tests/support/start_slurm.sh: a one-node cluster)
)
# Node.js and npm (the glTF validator): the machine's own where it has them (a NodeSource nodejs
# carries npm and conflicts with Debian's npm package), else Debian's.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  packages+=(nodejs npm)
fi
if [ "${1:-}" = "--fuzz" ]; then
  packages+=(clang libclang-rt-dev)  # libclang-rt-dev pulls libclang_rt.fuzzer for bookworm's clang 14
elif [ $# -gt 0 ]; then
  echo "usage: scripts/install-deps.sh [--fuzz]" >&2
  exit 2
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages are installed"
  exec "$(dirname "$0")/install-npm-tools.sh"
fi

as_root=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  as_root=(sudo)
fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
# Debian's postgresql package would create and start its own cluster; geolift runs its own instead.
if [ ! -e /etc/postgresql-common/createcluster.conf ]; then
  "${as_root[@]}" mkdir -p /etc/postgresql-common
  echo "create_main_cluster = false" | "${as_root[@]}" tee /etc/postgresql-common/createcluster.conf >/dev/null
fi
"${as_root[@]}" apt-get update -qq
"${as_root[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
"$(dirname "$0")/install-npm-tools.sh"
