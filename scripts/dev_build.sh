#!/usr/bin/env bash
# Developer build: compile the extension in build/dev and copy _core next to the Python
# sources, so `PYTHONPATH=python pytest` (or `pip install -e .`) sees the fresh module.
# Incremental: re-running rebuilds only what changed.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_TYPE=${BUILD_TYPE:-Release}
cmake -S . -B build/dev -G Ninja -DCMAKE_BUILD_TYPE="$BUILD_TYPE" -DSOFTKOOP_INPLACE=ON \
  -DSOFTKOOP_BUILD_TESTS="${SOFTKOOP_BUILD_TESTS:-OFF}" \
  -Dpybind11_DIR="$(python3 -m pybind11 --cmakedir)" -DPython_EXECUTABLE="$(command -v python3)" >/dev/null
cmake --build build/dev -j "${JOBS:-2}"
