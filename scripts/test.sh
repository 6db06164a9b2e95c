#!/usr/bin/env bash
# Runs the test suites with ctest, under a virtual X server when there is no display
# (the viewer tests open real GLFW windows). Extra arguments go to ctest.
#   scripts/test.sh              the release build's tests
#   scripts/test.sh --sanitize   the ASan+UBSan build's tests (EMBODY_SANITIZE=1 scripts/setup.sh)
#   scripts/test.sh --fast       the inner loop: tests labelled fast (ctest -L fast), no
#                                MakeHuman-heavy or model-training programs; combines
#                                with --sanitize
# Test programs run in parallel, one per core (each is single-threaded); the slow ones
# start first (their COST in tests/CMakeLists.txt).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${EMBODY_BUILD:-$repo/build}
sanitize=0
ctest_args=()
for arg in "$@"; do
  case $arg in
    --sanitize) sanitize=1 ;;
    --fast) ctest_args+=(-L fast) ;;
    *) ctest_args+=("$arg") ;;
  esac
done
set -- --parallel "$(nproc)" ${ctest_args[@]+"${ctest_args[@]}"}
if [ $sanitize = 1 ]; then
  build=$build-asan
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
  export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$repo/tests/lsan.supp}
fi
[ -d "$build" ] || { echo "no build in $build: run scripts/setup.sh first" >&2; exit 1; }
if [ -z "${DISPLAY:-}" ] && command -v xvfb-run > /dev/null; then
  xvfb-run -a -s "-screen 0 1280x1024x24" ctest --test-dir "$build" --output-on-failure "$@"
else
  ctest --test-dir "$build" --output-on-failure "$@"
fi
