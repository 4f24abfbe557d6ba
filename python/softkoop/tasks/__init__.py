"""The application: the main job of ``softkoop run`` (arm or grid), its config, report, figures.

This layer sits above the library (everything else under :mod:`softkoop`): it composes the
library's public pieces into jobs and writes run directories. Nothing in the library imports it.

* :mod:`softkoop.tasks.config`: schemas and checks of job configs, the embedded default;
* :mod:`softkoop.tasks.common`: the run context and the stages every job shares;
* :mod:`softkoop.tasks.arm`, :mod:`softkoop.tasks.grid`: the jobs;
* :mod:`softkoop.tasks.robustness`: the robustness suite of the model-only controller (its
  scenarios, models, references, metrics and table in ``robustness_*``), shared by the main job
  and ``benchmarks/bench_control.py``; :mod:`softkoop.tasks.planar_tip`: the arm's planar bends;
* :mod:`softkoop.tasks.run_dir`: run directories (replaced only by a finished run);
* :mod:`softkoop.tasks.report`, :mod:`softkoop.tasks.plots`: metrics, report, figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from softkoop.config import load_toml, merge
from softkoop.tasks import run_dir
from softkoop.tasks.arm import run_arm_job
from softkoop.tasks.common import RunContext, RunResult
from softkoop.tasks.config import (
    check_values,
    default_config_path,
    resolve_arm_config,
    resolve_grid_config,
)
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
        written by a previous run). The run is written next to it and moved into place when it
        has finished (:mod:`softkoop.tasks.run_dir`): a failed or interrupted run leaves a
        previous run at ``out`` untouched.
    force : bool
        Replace a previous run at ``out``.
    progress : bool
        Progress bars and stage messages on stderr.

    Returns
    -------
    RunResult

    Raises
    ------
    ConfigError
        A bad key or value anywhere in the config (checked before anything is written or
        simulated, :func:`softkoop.tasks.config.check_values`).
    softkoop.tasks.run_dir.RunDirectoryExists
        ``out`` holds something that may not be replaced (checked before anything is simulated).
    """
    import matplotlib

    matplotlib.use("Agg")
    if config is None or isinstance(config, (str, Path)):
        cfg = load_config(config)
    else:
        cfg = resolve_config(config)
    check_values(cfg)
    out = run_dir.check_run_dir(out, force=force)
    partial = run_dir.new_partial_run_dir(out)
    try:
        job = run_grid_job if cfg["run"]["job"] == "grid" else run_arm_job
        result = job(RunContext(cfg, partial, progress))
    except BaseException:  # failed or interrupted: the previous run at ``out`` stays as it was
        run_dir.discard_partial_run_dir(partial)
        raise
    return RunResult(
        path=run_dir.publish_run_dir(partial, out, force=force), metrics=result.metrics
    )
