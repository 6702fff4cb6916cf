#!/usr/bin/env bash
# Installs the npm validators the tests run on geolift's exports (globally, into `npm root -g`):
# the Khronos glTF validator (lift/writers/gltf_test.cc). Pinned versions; retried, since the
# registry may be slow to answer. Safe to run again: it installs only what is missing.
set -euo pipefail

tools=("gltf-validator@2.0.0-dev.3.10")

if ! command -v npm >/dev/null; then
  echo "install-npm-tools: npm is missing (scripts/install-deps.sh installs it)" >&2
  exit 1
fi
root="$(npm root -g)"
as_root=()
if [ ! -w "$(dirname "$root")" ] && [ "$(id -u)" -ne 0 ]; then as_root=(sudo); fi
for tool in "${tools[@]}"; do
  name="${tool%@*}"
  version="${tool##*@}"
  installed="$(node -p "require('$root/$name/package.json').version" 2>/dev/null || true)"
  if [ "$installed" = "$version" ]; then continue; fi
  for attempt in 1 2 3 4; do
    if "${as_root[@]}" npm install --global --no-audit --no-fund --loglevel=error \
        --fetch-retries=4 --fetch-retry-mintimeout=5000 "$tool"; then
      break
    fi
    if [ "$attempt" -eq 4 ]; then
      echo "install-npm-tools: could not install $tool from the npm registry" >&2
      exit 1
    fi
    sleep $((attempt * 10))
  done
done
echo "install-npm-tools: ${tools[*]} in $root"
