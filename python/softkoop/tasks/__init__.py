"""The application: the main job of ``softkoop run`` (arm or grid), its config, report, figures.

This layer sits above the library (everything else under :mod:`softkoop`): it composes the
library's public pieces into jobs and writes run directories. Nothing in the library imports it.

* :mod:`softkoop.tasks.config`: schemas and checks of job configs, the embedded default;
* :mod:`softkoop.tasks.common`: the run context and the stages every job shares;
* :mod:`softkoop.tasks.arm`, :mod:`softkoop.tasks.grid`: the jobs;
* :mod:`softkoop.tasks.report`, :mod:`softkoop.tasks.plots`: run directory, metrics, report, figures.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from softkoop.config import load_toml, merge
from softkoop.tasks.arm import run_arm_job
from softkoop.tasks.common import RunContext, RunResult
from softkoop.tasks.config import default_config_path, resolve_arm_config, resolve_grid_config
from softkoop.tasks.grid import run_grid_job

__all__ = ["RunResult", "default_config_path", "load_config", "resolve_config", "run"]


def resolve_config(raw: Mapping[str, Any]) -> dict:
    """Validate a raw job config and fill in defaults; ``run.job`` picks the schema (arm or grid).

    Raises
    ------
    ConfigError
        Naming the offending key and what is allowed.
    """
    job = (raw.get("run") or {}).get("job", "arm") if isinstance(raw, Mapping) else "arm"
    if job == "grid":
        return resolve_grid_config(raw)
    return resolve_arm_config(raw)


def load_config(path=None, *, seed: int | None = None) -> dict:
    """Load and resolve a job TOML file (default: the embedded ``arm_csu.toml``)."""
    raw = load_toml(default_config_path() if path is None else path)
    if seed is not None:
        raw = merge(raw, {"run": {"seed": int(seed)}, "data": {"dataset": {"seed": int(seed)}}})
    return resolve_config(raw)


def run(config, out, *, force: bool = False, progress: bool = True) -> RunResult:
    """Run the job a config describes (``run.job``: the arm main job, or the grid job) into ``out``.

    Parameters
    ----------
    config : mapping or path or None
        A raw or resolved job config, a TOML path, or None for the embedded default.
    out : path
        Run directory; refused if it exists and is not empty, unless ``force`` (and it was
        written by a previous run).
    progress : bool
        Progress bars and stage messages on stderr.

    Returns
    -------
    RunResult
    """
    import matplotlib

    matplotlib.use("Agg")
    if config is None or isinstance(config, (str, Path)):
        cfg = load_config(config)
    else:
        cfg = resolve_config(config)
    ctx = RunContext(cfg, out, force, progress)
    if cfg["run"]["job"] == "grid":
        return run_grid_job(ctx)
    return run_arm_job(ctx)
