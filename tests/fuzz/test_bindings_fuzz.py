"""Fuzz every softkoop._core entry point in a subprocess: a crash fails with the case that caused it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SECONDS = float(os.environ.get("SOFTKOOP_FUZZ_SECONDS", "25"))


@pytest.mark.parametrize("seed", [0, 1])
def test_bindings_never_crash(tmp_path, seed):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONFAULTHANDLER="1")
    # The package location of this process (PYTHONPATH=python in development, else the install).
    import softkoop

    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(softkoop.__file__).parents[1]), env.get("PYTHONPATH", "")]
    )
    # cwd = tmp_path: a fuzzed call that writes a file (a path argument) writes it there.
    proc = subprocess.run(
        [sys.executable, str(HERE / "fuzz_bindings.py"), str(seed), str(SECONDS)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=SECONDS + 90,
    )
    lines = proc.stdout.splitlines()
    last = [ln for ln in lines if ln.startswith("case ")][-1:] or ["<no case ran>"]
    assert proc.returncode == 0, (
        f"the fuzz process died (return code {proc.returncode}) on\n  {last[0]}\n"
        f"stderr tail:\n{proc.stderr[-3000:]}"
    )
    done = [ln for ln in lines if ln.startswith("FUZZ-DONE")]
    assert done, f"no summary line; last case {last[0]}"
    assert "never=[]" in done[0], done[0]  # every entry point was called at least once
