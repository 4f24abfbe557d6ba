#!/usr/bin/env bash
# Generate the type stubs of softkoop._core into python/softkoop/_core/*.pyi (committed).
#   scripts/stubs.sh          regenerate in place
#   scripts/stubs.sh --check  fail if the committed stubs differ from the built module (CI)
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# Generate from the installed module (run from a neutral directory so python/ is not imported).
(cd "$out" && python3 -m pybind11_stubgen softkoop._core -o "$out" >/dev/null 2>&1)
if [ "${1:-}" = "--check" ]; then
  if ! diff -ru python/softkoop/_core "$out/softkoop/_core"; then
    echo "stub drift: python/softkoop/_core/*.pyi differ from the compiled module; run scripts/stubs.sh" >&2
    exit 1
  fi
  echo "[stubs] up to date"
else
  rm -rf python/softkoop/_core
  cp -r "$out/softkoop/_core" python/softkoop/_core
  echo "[stubs] written to python/softkoop/_core"
fi
