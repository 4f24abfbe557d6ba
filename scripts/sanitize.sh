#!/usr/bin/env bash
# C++ tests once more under AddressSanitizer + UndefinedBehaviorSanitizer (CI runs this).
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSOFTKOOP_BUILD_TESTS=ON \
  -DSOFTKOOP_BUILD_PYTHON=OFF -DSOFTKOOP_SANITIZE=ON >/dev/null
cmake --build build/asan -j "${JOBS:-2}"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build/asan --output-on-failure --no-tests=error -j "${JOBS:-2}"
