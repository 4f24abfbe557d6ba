#!/usr/bin/env bash
# Build the documentation site into build/docs/html (guides, theory, API reference, results,
# changelog and the five notebooks with their outputs). Warnings are errors.
#
# The docs extra of pyproject.toml is installed into build/docs-venv, a virtual environment that
# sees the system site-packages (so softkoop and the test extras are importable there) but keeps
# Sphinx's pins out of them. softkoop must be importable: installed (scripts/setup.sh) or an
# in-place build on PYTHONPATH (scripts/dev_build.sh; PYTHONPATH=$PWD/python bash scripts/docs.sh).
# SOFTKOOP_EXECUTED_NOTEBOOKS=DIR reuses notebooks the test suite executed into DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=build/docs-venv
start=$(date +%s)

if [ ! -x "$VENV/bin/python" ] && ! "$PY" -m venv --system-site-packages "$VENV"; then
  # No venv module (e.g. a system Python without python3-venv): use the environment itself.
  echo "[docs] no virtual environment: installing the docs extra into $PY's environment" >&2
  rm -rf "$VENV"
fi
DPY="$VENV/bin/python"
[ -x "$DPY" ] || DPY=$(command -v "$PY")
mapfile -t reqs < <("$DPY" -c 'import tomllib
print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"]["docs"]))')
echo "[docs] pip install ${reqs[*]} (python: $DPY)"
"$DPY" -m pip install -q --disable-pip-version-check "${reqs[@]}"
"$DPY" -c 'import softkoop' || {
  echo "[docs] softkoop is not importable: run scripts/setup.sh, or scripts/dev_build.sh with PYTHONPATH=\$PWD/python" >&2
  exit 1
}

echo "[docs] staging build/docs/src"
"$DPY" scripts/docs_stage.py --out build/docs/src
echo "[docs] sphinx-build -W"
# A fresh environment every time (-E, html cleared): an incremental build would not repeat the
# warnings of pages it does not re-read.
rm -rf build/docs/html
"$DPY" -m sphinx -W --keep-going -E -q -b html -d build/docs/doctrees build/docs/src build/docs/html
echo "[docs] build/docs/html/index.html ($(( $(date +%s) - start )) s)"
