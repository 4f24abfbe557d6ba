#!/usr/bin/env bash
# C++ tests once more under AddressSanitizer + UndefinedBehaviorSanitizer (CI runs this).
set -euo pipefail
cd "$(dirname "$0")/.."
# -O1 with line tables only (-g1): the optimisation level the sanitizers' authors recommend, with
# line numbers in every report, and about a third of the -O2 -g compile time on 2 cores.
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSOFTKOOP_BUILD_TESTS=ON \
  -DSOFTKOOP_BUILD_PYTHON=OFF -DSOFTKOOP_SANITIZE=ON \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" >/dev/null
cmake --build build/asan -j "${JOBS:-2}"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build/asan --output-on-failure --no-tests=error -j "${JOBS:-2}"
