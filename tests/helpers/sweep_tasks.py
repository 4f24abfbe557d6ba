"""Sweep tasks for the tests (imported by name on Dask workers)."""

from __future__ import annotations

import os
from pathlib import Path


def quadratic(config, run_dir):
    """loss = (a - 1)^2 + b; appends a line to config['log'] so tests can count invocations."""
    a, b = config["model"]["a"], config["b"]
    if config.get("fail_on") is not None and a == config["fail_on"]:
        raise RuntimeError(f"planned failure at a={a}")
    with open(config["log"], "a") as fh:
        fh.write(f"{a},{b},{os.getpid()}\n")
    Path(run_dir, "artifact.txt").write_text("ok")
    return {"loss": (a - 1) ** 2 + b, "pid": os.getpid()}
