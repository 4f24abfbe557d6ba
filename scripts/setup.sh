#!/usr/bin/env bash
# One-time (and idempotent, quick when re-run) set-up on a fresh Debian 12/13 machine as root:
# apt packages for the C++ core, then the package with its test extras from this checkout.
#   EXTRAS=test|bench|... selects the pip extras (default: test).
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(libeigen3-dev libsuitesparse-dev libgtest-dev g++)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[setup] apt-get install ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PY=${PYTHON:-python3}
# Build requirements once, then build without isolation so the CMake build directory
# (build/<wheel tag>, see pyproject.toml) is reused and re-runs are incremental.
$PY -m pip install -q --disable-pip-version-check "scikit-build-core>=0.10" "pybind11>=2.12" "numpy>=1.24" ninja cmake
echo "[setup] pip install .[${EXTRAS:-test}] (incremental C++ build)"
$PY -m pip install -q --disable-pip-version-check --no-build-isolation ".[${EXTRAS:-test}]"
