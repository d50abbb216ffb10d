#!/usr/bin/env bash
# The whole test suite: set-up and build (scripts/setup.sh), the clang-format check, every
# ctest-registered test in the release build, then the unit, store, security and short end-to-end
# tests again under AddressSanitizer + UndefinedBehaviorSanitizer (the long simulated end-to-end
# runs, EXO_LONG_TESTS, stay in the release run). Prints each stage's wall time at the end. Exits
# non-zero on any failure.
#   scripts/test.sh                  # both builds: build/ and build-asan/
#   EXO_SANITIZE=0 scripts/test.sh   # release build only (quicker local runs)
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS="${EXO_JOBS:-2}"

stages=()
stage_start=$SECONDS
stage_done() {  # NAME: records the wall time since the previous stage ended.
  stages+=("$(printf '%-34s %5d s' "$1" $((SECONDS - stage_start)))")
  stage_start=$SECONDS
}
print_stages() {
  echo "== wall time by stage"
  printf '  %s\n' "${stages[@]}"
  printf '  %-34s %5d s\n' "total" "$SECONDS"
}
trap print_stages EXIT

scripts/setup.sh build
stage_done "set-up and release build"

echo "== clang-format check"
mapfile -t sources < <(git ls-files '*.cc' '*.h' '*.proto' 2>/dev/null || true)
if [ "${#sources[@]}" -gt 0 ]; then
  clang-format --dry-run --Werror "${sources[@]}"
fi
echo "clang-format: ${#sources[@]} files clean"
stage_done "clang-format check"

echo "== tests (build/)"
ctest --test-dir build -j "$JOBS" --output-on-failure --timeout 300
stage_done "release tests"

if [ "${EXO_SANITIZE:-1}" != "0" ]; then
  echo "== tests under ASan + UBSan (build-asan/)"
  # -O1 with assertions on: sanitizers need no -O0, and the simulator's tests are 20x slower at -O0.
  # Line tables (-g1, EXO_FULL_DEBUG_INFO=OFF) are all the sanitizers' reports use.
  scripts/setup.sh build-asan -DEXO_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g" -DEXO_BUILD_BENCHMARKS=OFF -DEXO_LONG_TESTS=OFF
  stage_done "sanitizer build"
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir build-asan -j "$JOBS" --output-on-failure --timeout 600
  stage_done "sanitizer tests"
fi
