"""Parameter sweeps on Dask: a grid over config keys, one task and one run directory per point.

A sweep spec (TOML) names a *task*, a base config and a grid of dotted config keys::

    [sweep]
    name = "arm-resolution"
    task = "softkoop.sweep:dataset_task"   # 'module:callable', see below
    metric = "trajectories_per_s"          # column drawn in summary.png
    x = "system.overrides.n_elements"      # its x axis (default: the first grid key)
    base_config = "data_deep.toml"         # optional, relative to the spec file

    [base]                                 # inline base config (merged over base_config)
    dataset = { n_train = 8, n_steps = 100 }

    [grid]                                 # Cartesian product of these lists
    "system.overrides.n_elements" = [10, 20, 40]
    "dataset.chunk_size" = [4, 8]

The task is ``fn(config: dict, run_dir: pathlib.Path) -> dict`` returning scalar metrics. Each
grid point runs as one Dask task (LocalCluster by default, or ``scheduler=`` an existing one); its
run directory ``OUT/runs/<id>/`` receives ``config.json``, then ``metrics.json`` and finally the
``DONE`` marker (atomic writes). The id is a hash of the task name and the full config of the
point, so re-running a sweep skips finished points, re-runs failed or interrupted ones, and a
changed base config yields new ids instead of reusing stale results. The results table
``OUT/results.csv`` and ``OUT/summary.png`` are rewritten from the run directories at the end.
"""

from __future__ import annotations

import copy
import csv
import itertools
import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from softkoop.config import (
    REQUIRED,
    ConfigError,
    Field,
    config_hash,
    load_toml,
    merge,
    resolve,
    set_dotted,
)
from softkoop.data import store

__all__ = [
    "SWEEP_SCHEMA",
    "SweepSpec",
    "SweepResult",
    "load_sweep_spec",
    "run_sweep",
    "dataset_task",
    "edmd_task",
]

SWEEP_SCHEMA: dict = {
    "sweep": {
        "name": Field(str, "sweep", doc="label used in the table and plot"),
        "task": Field(
            str, REQUIRED, doc="'module:callable' taking (config, run_dir) and returning metrics"
        ),
        "out": Field(
            str, None, doc="output directory (relative to the spec file); --out overrides"
        ),
        "metric": Field(
            str, None, doc="metric drawn in summary.png (default: the first one returned)"
        ),
        "x": Field(
            str, None, doc="grid key on the x axis of summary.png (default: the first grid key)"
        ),
        "base_config": Field(
            str, None, doc="TOML file with the base config (relative to the spec file)"
        ),
    },
    "base": Field(dict, {}, doc="inline base config, merged over base_config"),
    "grid": Field(dict, REQUIRED, doc="dotted config key -> list of values"),
}


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: task, base config, grid, output directory."""

    name: str
    task: str
    base: dict
    grid: dict
    out: Path | None
    metric: str | None
    x: str | None

    def points(self) -> list[dict]:
        """Every grid point as ``{dotted key: value}`` (Cartesian product, keys in spec order)."""
        keys = list(self.grid)
        return [
            dict(zip(keys, values)) for values in itertools.product(*(self.grid[k] for k in keys))
        ]

    def config_for(self, point: Mapping) -> dict:
        cfg = copy.deepcopy(self.base)
        for k, v in point.items():
            set_dotted(cfg, k, copy.deepcopy(v))
        return cfg

    def run_id(self, point: Mapping) -> str:
        return config_hash({"task": self.task, "config": self.config_for(point)})[:16]


@dataclass
class SweepResult:
    """Outcome of :func:`run_sweep`: table rows and paths."""

    out: Path
    rows: list[dict]
    ran: int
    skipped: int
    failed: int
    table: Path
    plot: Path | None
    wall_s: float = 0.0
    columns: list[str] = field(default_factory=list)


def load_sweep_spec(spec: Mapping | str | Path) -> SweepSpec:
    """Validate a sweep spec (mapping or TOML path).

    Raises
    ------
    ConfigError
        Unknown key, missing task/grid, an empty or non-list grid entry, a metric/x naming
        nothing, ... (the message names the key and the value).
    """
    here = Path.cwd()
    if isinstance(spec, (str, Path)):
        here = Path(spec).resolve().parent
        spec = load_toml(spec)
    cfg = resolve(spec, SWEEP_SCHEMA)
    s = cfg["sweep"]
    if s["task"].count(":") != 1:
        raise ConfigError(
            f"config key 'sweep.task': value {s['task']!r} is not allowed; expected 'module:callable'"
        )
    grid = cfg["grid"]
    if not grid:
        raise ConfigError(
            "config key 'grid': value {} is not allowed; give at least one key = [values]"
        )
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ConfigError(
                f"config key 'grid.{k}': value {v!r} is not allowed; expected a non-empty array of values"
            )
        if any(not p for p in k.split(".")):
            raise ConfigError(
                f"config key 'grid.{k}': not a dotted config key such as 'dataset.n_train'"
            )
    base: dict = {}
    if s["base_config"]:
        path = Path(s["base_config"])
        base = load_toml(path if path.is_absolute() else here / path)
    base = merge(base, cfg["base"])
    if s["x"] is not None and s["x"] not in grid:
        raise ConfigError(
            f"config key 'sweep.x': value {s['x']!r} is not allowed; allowed: {', '.join(map(repr, grid))}"
        )
    out = None
    if s["out"]:
        out = Path(s["out"]) if Path(s["out"]).is_absolute() else here / s["out"]
    return SweepSpec(
        name=s["name"], task=s["task"], base=base, grid=grid, out=out, metric=s["metric"], x=s["x"]
    )


def _run_point(task: str, config: dict, run_dir: str, point: dict) -> dict:
    """One sweep task (runs on a Dask worker): returns a row; never raises for task errors."""
    from softkoop.data.systems import import_callable

    rd = Path(run_dir)
    rd.mkdir(parents=True, exist_ok=True)
    store.atomic_write_json(rd / "config.json", {"task": task, "point": point, "config": config})
    (rd / "error.txt").unlink(missing_ok=True)
    t0 = time.perf_counter()
    try:
        metrics = import_callable(task)(copy.deepcopy(config), rd)
        if not isinstance(metrics, Mapping):
            raise TypeError(
                f"task {task!r} returned {type(metrics).__name__}, expected a dict of metrics"
            )
        metrics = {str(k): _scalar(v, k) for k, v in metrics.items()}
    except Exception:
        (rd / "error.txt").write_text(traceback.format_exc())
        return {
            "status": "failed",
            "wall_s": time.perf_counter() - t0,
            "error": traceback.format_exc(limit=1).strip().splitlines()[-1],
        }
    wall = time.perf_counter() - t0
    store.atomic_write_json(rd / "metrics.json", {"metrics": metrics, "wall_s": wall})
    store.atomic_write_json(rd / "DONE", {"finished": store.utc_now()})
    return {"status": "done", "wall_s": wall, **metrics}


def _scalar(v: Any, key: str):
    if isinstance(v, bool) or isinstance(v, (int, str)):
        return v
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise TypeError(
            f"metric {key!r}: expected a number or string, got {type(v).__name__}"
        ) from None
    return f if math.isfinite(f) else None


def _finished_row(run_dir: Path) -> dict | None:
    if not (run_dir / "DONE").is_file():
        return None
    try:
        rec = store.read_json(run_dir / "metrics.json")
    except (OSError, ValueError):
        return None
    return {"status": "done", "wall_s": rec["wall_s"], **rec["metrics"]}


def run_sweep(
    spec: Mapping | str | Path | SweepSpec,
    out: str | Path | None = None,
    *,
    client=None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
) -> SweepResult:
    """Run (or resume) a sweep and write ``results.csv`` and ``summary.png`` into ``out``.

    Parameters
    ----------
    spec
        A :class:`SweepSpec`, a spec mapping or a TOML path.
    out
        Output directory (default: ``sweep.out`` of the spec).
    client
        An existing ``distributed.Client``. Otherwise one is created: ``scheduler`` (address of a
        running cluster) or a LocalCluster of ``n_workers`` single-threaded processes on loopback.
    progress
        tqdm bar over grid points on stderr.

    Returns
    -------
    SweepResult
        Rows (one per grid point: run id, grid values, status, wall_s, metrics), counts, paths.
    """
    from tqdm.auto import tqdm

    from softkoop.data.cluster import dask_client

    t0 = time.perf_counter()
    spec = spec if isinstance(spec, SweepSpec) else load_sweep_spec(spec)
    out = Path(out) if out is not None else spec.out
    if out is None:
        raise ValueError("out: no output directory; pass out= (--out) or set sweep.out in the spec")
    out = out.expanduser().absolute()  # run directories are written by workers
    store.check_writable(out)
    points = spec.points()
    ids = [spec.run_id(p) for p in points]
    rows: dict[str, dict] = {}
    todo = []
    for rid, p in zip(ids, points):
        row = _finished_row(out / "runs" / rid)
        if row is None:
            todo.append((rid, p))
        else:
            rows[rid] = row
    if rows and progress:
        print(
            f"softkoop sweep: resuming {out}: {len(rows)} of {len(points)} runs already done",
            file=sys.stderr,
        )
    if todo:
        bar = tqdm(
            total=len(points),
            initial=len(rows),
            unit="run",
            desc=spec.name,
            disable=not progress,
            file=sys.stderr,
        )
        try:
            if client is None:
                with dask_client(scheduler, n_workers=n_workers) as c:
                    _submit(c, spec, out, todo, rows, bar)
            else:
                _submit(client, spec, out, todo, rows, bar)
        finally:
            bar.close()
    table_rows = []
    for rid, p in zip(ids, points):
        table_rows.append(
            {
                "run": rid,
                **{k: _cell(v) for k, v in p.items()},
                **rows.get(rid, {"status": "missing"}),
            }
        )
    columns = _columns(table_rows, list(spec.grid))
    table = out / "results.csv"
    _write_csv(table, table_rows, columns)
    plot = _summary_plot(out / "summary.png", spec, table_rows)
    ran = len(todo)
    failed = sum(r["status"] != "done" for r in table_rows)
    return SweepResult(
        out=out,
        rows=table_rows,
        ran=ran,
        skipped=len(points) - ran,
        failed=failed,
        table=table,
        plot=plot,
        wall_s=time.perf_counter() - t0,
        columns=columns,
    )


def _submit(client, spec: SweepSpec, out: Path, todo, rows: dict, bar) -> None:
    from distributed import as_completed

    futures = {}
    for rid, p in todo:
        fut = client.submit(
            _run_point,
            spec.task,
            spec.config_for(p),
            str(out / "runs" / rid),
            p,
            key=f"sweep-{rid}",
            pure=False,
        )
        futures[fut] = rid
    try:
        for fut in as_completed(list(futures)):
            rows[futures[fut]] = fut.result()
            bar.update(1)
    except BaseException:
        client.cancel(list(futures))
        raise


def _cell(v: Any):
    return v if isinstance(v, (int, float, str, bool)) else str(v)


def _columns(rows: list[dict], grid_keys: list[str]) -> list[str]:
    cols = ["run", *grid_keys, "status", "wall_s"]
    for r in rows:
        for k in r:
            if k not in cols and k != "error":
                cols.append(k)
    return cols + ["error"]


def _write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k, "")) for k in columns})
    tmp.replace(path)


def _summary_plot(path: Path, spec: SweepSpec, rows: list[dict]) -> Path | None:
    """metric vs the x grid key, one line per combination of the other grid keys."""
    done = [r for r in rows if r["status"] == "done"]
    if not done:
        return None
    reserved = {"run", "status", "wall_s", "error", *spec.grid}
    metric = spec.metric or next(
        (k for k in done[0] if k not in reserved and isinstance(done[0][k], (int, float))), "wall_s"
    )
    if metric not in done[0]:
        raise ConfigError(
            f"config key 'sweep.metric': value {metric!r} is not a metric returned by the task; "
            f"returned: {', '.join(k for k in done[0] if k not in reserved)}"
        )
    x = spec.x or next(iter(spec.grid))
    others = [k for k in spec.grid if k != x]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    groups: dict[tuple, list] = {}
    for r in done:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    numeric_x = all(isinstance(r[x], (int, float)) and not isinstance(r[x], bool) for r in done)
    for key, rs in list(groups.items())[:12]:
        rs = sorted(rs, key=lambda r: r[x]) if numeric_x else rs
        label = ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in zip(others, key)) or None
        xs = [r[x] if numeric_x else str(r[x]) for r in rs]
        ax.plot(
            xs,
            [r[metric] if r[metric] is not None else float("nan") for r in rs],
            "o-",
            label=label,
        )
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
    ax.set_title(spec.name)
    if others:
        ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)
    return path


def dataset_task(config: dict, run_dir: Path) -> dict:
    """Built-in sweep task: generate the dataset ``config`` in ``run_dir/data``; report throughput
    and output statistics (``n_trajectories``, ``gen_wall_s``, ``trajectories_per_s``, ``y_rms``,
    ``y_absmax``)."""
    import numpy as np

    from softkoop.data import generate, open_dataset

    rep = generate(config, Path(run_dir) / "data", threads=1, progress=False)
    ds = open_dataset(rep.path)
    y = ds.load("all").y
    return {
        "n_trajectories": rep.n_trajectories,
        "gen_wall_s": rep.wall_s,
        "trajectories_per_s": rep.trajectories_per_s,
        "y_rms": float(np.sqrt(np.mean(y**2))),
        "y_absmax": float(np.max(np.abs(y))),
    }


EDMD_TASK_SCHEMA: dict = {
    "dataset_dir": Field(
        str, None, doc="an existing, complete dataset directory (shared by all points)"
    ),
    "data": Field(dict, None, doc="a dataset config, generated into run_dir/data (per point)"),
    "edmd": Field(dict, {}, doc="keyword arguments of softkoop.EDMD (delays, degree, alpha, ...)"),
    "length": Field(
        float, 1.0, minimum=0.0, exclusive_minimum=True, doc="normalising length of eq. 2.14, m"
    ),
}


def edmd_task(config: dict, run_dir: Path) -> dict:
    """Built-in sweep task: fit ``softkoop.EDMD`` on the training split, score on validation.

    ``config`` keys: ``dataset_dir`` (a complete dataset, shared by every point: use it to sweep
    delays, degree, ...) or ``data`` (a dataset config generated per point: use it to sweep the
    system, e.g. ``data.system.overrides.n_elements``); ``edmd`` (EDMD keyword arguments);
    ``length`` (eq. 2.14 normaliser, m). Metrics: ``val_error`` and ``train_error`` (eq. 2.14
    averaged over time and trajectories), ``fit_s``, ``n_pairs``, ``n_features``.
    """
    from softkoop.data import generate, open_dataset
    from softkoop.edmd import EDMD

    cfg = resolve(config, EDMD_TASK_SCHEMA)
    if (cfg["dataset_dir"] is None) == (cfg["data"] is None):
        raise ConfigError(
            "config keys 'dataset_dir' and 'data': give exactly one "
            f"(got dataset_dir={cfg['dataset_dir']!r}, data={'<table>' if cfg['data'] else None})"
        )
    path = (
        cfg["dataset_dir"]
        or generate(cfg["data"], Path(run_dir) / "data", threads=1, progress=False).path
    )
    ds = open_dataset(path)
    train, val = ds.train, ds.validation
    if len(val) == 0:
        raise ValueError(
            f"dataset {str(path)!r} has no validation trajectories (dataset.n_validation = 0)"
        )
    t0 = time.perf_counter()
    est = EDMD(**cfg["edmd"]).fit(list(train.y), list(train.aligned_inputs()))
    fit_s = time.perf_counter() - t0
    return {
        "val_error": est.score(list(val.y), list(val.aligned_inputs()), length=cfg["length"]),
        "train_error": est.score(list(train.y), list(train.aligned_inputs()), length=cfg["length"]),
        "fit_s": fit_s,
        "n_pairs": int(est.fit_info_["n_pairs"]),
        "n_features": int(est.A_.shape[0]),
    }
