#!/usr/bin/env bash
# The README test command: set up, then run every C++ (ctest) and Python (pytest) test.
# Fails on any failing test and when no test was collected.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

echo "[test] C++ tests (GoogleTest via ctest, built by setup.sh in build/wheel)"
ctest --test-dir build/wheel --output-on-failure --no-tests=error -j "${JOBS:-2}"

echo "[test] Python tests (pytest)"
# Run from the repository root: tests import the *installed* softkoop (import-mode=importlib
# keeps python/ off sys.path). pytest exits 5 when nothing was collected, which fails here too.
python3 -m pytest "$@"
