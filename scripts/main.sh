#!/usr/bin/env bash
# The README main-job command: set up, then run the end-to-end demo on the embedded default
# config (configs/arm_csu.toml) into runs/main (pass other `softkoop run` arguments to override).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ $# -eq 0 ]; then
  set -- --out runs/main --force
fi
softkoop run "$@"
