#!/usr/bin/env bash
# Fuzzes every parser for a bounded time: builds the libFuzzer targets (tests/fuzz, GEOLIFT_FUZZ=ON)
# with clang, AddressSanitizer and UBSan in build-fuzz/, then runs each from its seeds
# (tests/fuzz/seeds/<target>) for FUZZ_SECONDS (default 10), FUZZ_JOBS at a time (default 2).
# Installs clang with scripts/install-deps.sh --fuzz when it is missing.
#   scripts/fuzz.sh                 # every target
#   FUZZ_SECONDS=300 scripts/fuzz.sh ply las
# A crash, a sanitizer report, a hang (FUZZ_TIMEOUT s per input, default 5) or an allocation over
# FUZZ_MALLOC_MB (default 1024) fails the run; the input is left in build-fuzz/findings/<target>/.
# Fix it, then keep the input as a regression: tests/fuzz/regressions/<target>/<name> (replayed by
# fuzz_replay_test in every ordinary build). The corpus a run grows stays in build-fuzz/corpus/.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${FUZZ_SECONDS:-10}
jobs=${FUZZ_JOBS:-2}
timeout_s=${FUZZ_TIMEOUT:-5}
malloc_mb=${FUZZ_MALLOC_MB:-1024}
build=build-fuzz

if ! command -v clang++ >/dev/null || ! compgen -G "/usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a" >/dev/null; then
  scripts/install-deps.sh --fuzz
fi

launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
# -O1 with assertions (no NDEBUG): Eigen's and the parsers' own checks stay on.
mkdir -p "$build"
cmake -S . -B "$build" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DGEOLIFT_FUZZ=ON \
  -DGEOLIFT_BUILD_TESTS=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  "${launcher[@]}" >"$build/configure.log" 2>&1 || { cat "$build/configure.log" >&2; exit 1; }
nice -n 5 cmake --build "$build" --target fuzz_all -j "$jobs"

if [ $# -gt 0 ]; then
  targets=("$@")
else
  mapfile -t targets < <(cd tests/fuzz/seeds && ls)
fi

run_one() {
  local target=$1
  local corpus=$build/corpus/$target findings=$build/findings/$target
  local kept=tests/fuzz/regressions/$target
  mkdir -p "$corpus" "$findings"
  local dirs=("$corpus" "tests/fuzz/seeds/$target")
  [ -d "$kept" ] && dirs+=("$kept")  # replayed first, under the sanitizers
  # The leak checker is off: a parser that throws mid-way may keep a static cache, and leaks are
  # not what this looks for.
  if "$build/bin/fuzz_$target" "${dirs[@]}" \
      -max_total_time="$seconds" -timeout="$timeout_s" -malloc_limit_mb="$malloc_mb" \
      -rss_limit_mb=$((malloc_mb * 2)) -max_len=65536 -detect_leaks=0 -print_final_stats=1 \
      -artifact_prefix="$findings/" >"$build/fuzz-$target.log" 2>&1; then
    echo "fuzz: $target: $(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "$build/fuzz-$target.log" | grep -o '[0-9]*$') inputs, no finding"
  else
    echo "fuzz: $target: FINDING (log: $build/fuzz-$target.log, input in $findings/)" >&2
    grep -m3 -E 'ERROR|runtime error|SUMMARY|Exception|deadly signal|timeout|malloc' "$build/fuzz-$target.log" >&2 || true
    return 1
  fi
}
export -f run_one
export build seconds timeout_s malloc_mb
printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}'
