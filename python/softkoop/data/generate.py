"""Generate a dataset from a config: schedules -> batch simulator -> chunked, committed storage.

Work is split into chunks of ``dataset.chunk_size`` trajectories (the unit of commit and of
resume). Locally, chunks run one after the other, each on the batch C++ simulator with its
threads; on Dask (``client=``), each chunk is one task that rebuilds the model on its worker,
simulates and commits its chunk itself, so only tiny commit records travel back. Re-running the
same call resumes: committed chunks are skipped, a changed config is refused
(:class:`~softkoop.data.store.DatasetMismatchError`) and never mixed into the old data.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

import softkoop
from softkoop._validation import positive_int
from softkoop.config import ConfigError, config_hash

from . import store
from .config import resolve_dataset_config
from .schedules import Schedule
from .systems import build_model, model_config, simulate_batch

__all__ = ["generate", "plan_dataset", "GenerationReport", "DatasetPlan"]


@dataclass(frozen=True)
class DatasetPlan:
    """What a config will produce (computed before any simulation)."""

    config: dict
    model_config: dict
    config_hash: str
    n_train: int
    n_validation: int
    n_steps: int
    sample_dt: float
    n_inputs: int
    n_outputs: int
    chunk_size: int
    state_shapes: dict | None  # name -> per-sample shape of each recorded state field

    @property
    def n_trajectories(self) -> int:
        return self.n_train + self.n_validation

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.n_trajectories / self.chunk_size)

    def chunk_range(self, chunk: int) -> tuple[int, int]:
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.n_trajectories)

    def identity(self) -> dict:
        """Everything that determines the stored numbers (hashed to refuse mismatched resumes)."""
        return {
            "format_version": store.FORMAT_VERSION,
            "softkoop_version": softkoop.__version__,
            # The preset name is only a shorthand: the resolved values are what count.
            "config": {k: v for k, v in self.config.items() if k != "preset"},
            "model_config": self.model_config,
        }

    def bytes_estimate(self) -> int:
        per_traj = (self.n_steps + 1) * self.n_outputs + self.n_steps * self.n_inputs
        for shape in (self.state_shapes or {}).values():
            per_traj += (self.n_steps + 1) * int(np.prod(shape))
        return 8 * per_traj * self.n_trajectories


@dataclass(frozen=True)
class GenerationReport:
    """Outcome of :func:`generate`."""

    path: Path
    n_trajectories: int
    n_chunks: int
    chunks_skipped: int
    chunks_generated: int
    wall_s: float

    @property
    def trajectories_per_s(self) -> float:
        done = (self.chunks_generated / max(self.n_chunks, 1)) * self.n_trajectories
        return done / self.wall_s if self.wall_s > 0 else float("nan")


def _n_steps(ds: dict, dt: float) -> int:
    if ds["n_steps"] is not None:
        return ds["n_steps"]
    steps = ds["duration"] / dt
    n = int(round(steps))
    if n < 1 or abs(steps - n) > 1e-6 * max(1.0, steps):
        raise ConfigError(
            f"config key 'dataset.duration': value {ds['duration']!r} is not allowed; it must be a positive "
            f"multiple of the model's sample time {dt!r} s"
        )
    return n


def plan_dataset(config: Mapping[str, Any] | str | Path) -> DatasetPlan:
    """Resolve ``config`` and build its model to learn the dataset's shapes (no simulation,
    except one single-step probe when ``record_state`` is on, to learn the state shape)."""
    cfg = resolve_dataset_config(config)
    model = build_model(cfg["system"])
    dt = float(model.sample_dt)
    ds = cfg["dataset"]
    n_steps = _n_steps(ds, dt)
    if int(model.n_inputs) == 0 and ds["n_train"] + ds["n_validation"] > 1:
        raise ConfigError(
            f"config keys 'dataset.n_train' / 'dataset.n_validation': system {cfg['system']['kind']!r} has no "
            f"inputs, so all {ds['n_train'] + ds['n_validation']} trajectories would be identical; use n_train = 1 "
            "and n_validation = 0"
        )
    check_dt = getattr(model, "check_dt", None)
    if check_dt is not None:
        try:
            check_dt()
        except ValueError as exc:
            raise ConfigError(f"config key 'system.overrides': {exc}") from None
    state_shapes = None
    if ds["record_state"]:
        probe = simulate_batch(
            model,
            cfg["system"]["kind"],
            np.zeros((1, 1, int(model.n_inputs))),
            threads=1,
            record_state=True,
        )
        state_shapes = {k: tuple(int(s) for s in v.shape[2:]) for k, v in probe["state"].items()}
    mcfg = model_config(model)
    plan = DatasetPlan(
        config=cfg,
        model_config=mcfg,
        config_hash="",
        n_train=ds["n_train"],
        n_validation=ds["n_validation"],
        n_steps=n_steps,
        sample_dt=dt,
        n_inputs=int(model.n_inputs),
        n_outputs=int(model.n_outputs),
        chunk_size=ds["chunk_size"],
        state_shapes=state_shapes,
    )
    return DatasetPlan(**{**plan.__dict__, "config_hash": config_hash(plan.identity())})


def _flatten(d: Any, prefix: str = "") -> dict:
    if not isinstance(d, Mapping):
        return {prefix.rstrip("."): d}
    out: dict = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}."))
    return out


def _mismatch_message(root: Path, old: dict, new: dict) -> str:
    a, b = _flatten(old), _flatten(new)
    absent = object()

    def show(d, k):
        v = d.get(k, absent)
        return "<absent>" if v is absent else repr(v)

    def name(k):
        return k[len("config.") :] if k.startswith("config.") else k

    diffs = [
        f"{name(k)}: existing {show(a, k)}, requested {show(b, k)}"
        for k in sorted(set(a) | set(b))
        if a.get(k, absent) != b.get(k, absent)
    ]
    shown = "; ".join(diffs[:6]) + (f"; and {len(diffs) - 6} more" if len(diffs) > 6 else "")
    return (
        f"out: {str(root)!r} holds a dataset generated from a different configuration ({shown}). "
        "Refusing to mix them: use another --out directory, or delete the old dataset to regenerate."
    )


def _manifest(plan: DatasetPlan) -> dict:
    return {
        "format": store.FORMAT,
        "format_version": store.FORMAT_VERSION,
        "softkoop_version": softkoop.__version__,
        "created": store.utc_now(),
        "config": plan.config,
        "model_config": plan.model_config,
        "config_hash": plan.config_hash,
        "n_trajectories": plan.n_trajectories,
        "n_train": plan.n_train,
        "n_validation": plan.n_validation,
        "n_steps": plan.n_steps,
        "sample_dt": plan.sample_dt,
        "n_inputs": plan.n_inputs,
        "n_outputs": plan.n_outputs,
        "state_shapes": {k: list(v) for k, v in plan.state_shapes.items()}
        if plan.state_shapes
        else None,
        "chunk_size": plan.chunk_size,
        "n_chunks": plan.n_chunks,
        "seeds": {
            "root_seed": plan.config["dataset"]["seed"],
            "scheme": "trajectory i: numpy Generator(PCG64(SeedSequence([root_seed, i])))",
        },
        "split": {"train": [0, plan.n_train], "validation": [plan.n_train, plan.n_trajectories]},
    }


def _ensure_arrays(root: Path, plan: DatasetPlan) -> None:
    """Create the zarr group and arrays if absent (idempotent, so a crash here is resumable)."""
    import zarr
    from zarr.codecs import Crc32cCodec, ZstdCodec

    # zstd, then a CRC-32C of the compressed bytes: zarr verifies it on every chunk it decodes.
    compressors = [ZstdCodec(), Crc32cCodec()]
    g = zarr.open_group(str(store.arrays_path(root)), mode="a")
    N, T, c = plan.n_trajectories, plan.n_steps, plan.chunk_size
    specs = {
        "y": ((N, T + 1, plan.n_outputs), (c, T + 1, plan.n_outputs)),
        "u": ((N, T, plan.n_inputs), (c, T, plan.n_inputs)),
    }
    for name, shape in (plan.state_shapes or {}).items():
        specs[f"state/{name}"] = ((N, T + 1, *shape), (c, T + 1, *shape))
    for name, (shape, chunks) in specs.items():
        if name not in g:
            g.create_array(
                name,
                shape=shape,
                chunks=chunks,
                dtype="float64",
                fill_value=np.nan,
                compressors=compressors,
            )
    if "t" not in g:
        t = g.create_array(
            "t",
            shape=(T + 1,),
            chunks=(T + 1,),
            dtype="float64",
            fill_value=np.nan,
            compressors=compressors,
        )
        t[:] = np.arange(T + 1, dtype=np.float64) * plan.sample_dt


def _prepare(root: Path, plan: DatasetPlan) -> None:
    store.check_writable(root)
    mpath = store.manifest_path(root)
    if mpath.exists():
        try:
            existing = store.read_json(mpath)
        except (OSError, ValueError) as exc:
            raise store.DatasetMismatchError(
                f"out: {str(mpath)!r} is unreadable ({exc}); not a usable dataset"
            ) from None
        if existing.get("config_hash") != plan.config_hash:
            old = {
                "format_version": existing.get("format_version"),
                "softkoop_version": existing.get("softkoop_version"),
                "config": {
                    k: v for k, v in (existing.get("config") or {}).items() if k != "preset"
                },
                "model_config": existing.get("model_config"),
            }
            raise store.DatasetMismatchError(_mismatch_message(root, old, plan.identity()))
    else:
        leftovers = [p.name for p in root.iterdir() if not p.name.startswith(".")]
        if leftovers:
            raise ValueError(
                f"out: {str(root)!r} is not empty and holds no softkoop dataset (found {', '.join(sorted(leftovers)[:5])}); "
                "choose a new or empty directory"
            )
        store.check_free_space(root, plan.bytes_estimate())
        store.atomic_write_json(mpath, _manifest(plan))
    _ensure_arrays(root, plan)


def _plan_payload(plan: DatasetPlan) -> dict:
    d = dict(plan.__dict__)
    d["state_shapes"] = (
        {k: list(v) for k, v in plan.state_shapes.items()} if plan.state_shapes else None
    )
    return d


def _plan_from_payload(d: dict) -> DatasetPlan:
    d = dict(d)
    d["state_shapes"] = (
        {k: tuple(v) for k, v in d["state_shapes"].items()} if d["state_shapes"] else None
    )
    return DatasetPlan(**d)


def run_chunk(
    root: str | Path,
    plan: DatasetPlan | dict,
    chunk: int,
    *,
    threads: int | None = None,
    on_done=None,
) -> dict:
    """Simulate and commit one chunk; returns its commit record. Safe to run on any Dask worker
    that sees ``root`` (a shared filesystem) and can import the system's factory. ``on_done(k)``
    reports k more simulated trajectories (progress bars)."""
    import zarr

    root = Path(root)
    if isinstance(plan, dict):
        plan = _plan_from_payload(plan)
    t0, c0 = time.perf_counter(), time.process_time()
    cfg = plan.config
    start, stop = plan.chunk_range(chunk)
    model = build_model(cfg["system"])
    U = Schedule.from_config(cfg["schedule"]).sample_batch(
        plan.n_steps, plan.n_inputs, plan.sample_dt, cfg["dataset"]["seed"], range(start, stop)
    )
    sim = simulate_batch(
        model,
        cfg["system"]["kind"],
        U,
        threads=threads,
        record_state=plan.state_shapes is not None,
        on_done=on_done,
    )
    bad = [start + i for i in range(stop - start) if not np.all(np.isfinite(sim["y"][i]))]
    if bad:
        raise RuntimeError(
            f"simulation produced non-finite outputs for trajectories {bad[:10]}; chunk {chunk} not committed"
        )
    g = zarr.open_group(str(store.arrays_path(root)), mode="r+")
    arrays = {"u": U, "y": sim["y"]}
    for name in plan.state_shapes or {}:
        arrays[f"state/{name}"] = sim["state"][name]
    for name, values in arrays.items():
        g[name][start:stop] = values
    # The data must be durable before the record that vouches for it.
    for name, values in arrays.items():
        arr = g[name]
        key = arr.metadata.encode_chunk_key((chunk,) + (0,) * (values.ndim - 1))
        store.fsync_file(store.arrays_path(root) / name / key)
    record = {
        "chunk": chunk,
        "start": start,
        "stop": stop,
        "config_hash": plan.config_hash,
        "crc32": {name: store.checksum(values) for name, values in arrays.items()},
        # CPU seconds of this process (all threads) while making the chunk: with one chunk at a
        # time per process this is the chunk's own work, the load-independent cost figure.
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "finished": store.utc_now(),
    }
    store.atomic_write_json(store.commit_path(root, chunk), record)
    return record


def generate(
    config: Mapping[str, Any] | str | Path,
    out: str | Path,
    *,
    client=None,
    threads: int | None = None,
    progress: bool = True,
) -> GenerationReport:
    """Generate (or resume) the dataset described by ``config`` into directory ``out``.

    Parameters
    ----------
    config
        A dataset config mapping or a TOML path (see :mod:`softkoop.data.config`).
    out
        Output directory: new, empty, or holding an interrupted run of the *same* config.
    client
        A ``dask.distributed.Client``: run each chunk as a task on its workers (they must see
        ``out``). ``None`` runs locally on the batch simulator's threads.
    threads
        Simulator threads per chunk (local run; ``None`` = all cores). Dask tasks use 1 thread
        each unless given.
    progress
        Show a tqdm bar (trajectories) on stderr.

    Returns
    -------
    GenerationReport
        Paths and counts; open the data with :func:`softkoop.data.open_dataset`.

    Raises
    ------
    ConfigError
        Invalid config (names the key, value and what is allowed).
    DatasetMismatchError
        ``out`` holds a dataset from a different config / softkoop version.
    OSError, PermissionError
        ``out`` is not writable or too small (checked before simulating), or a write failed
        (the chunk being written is then not committed).
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    if threads is not None:
        threads = positive_int(threads, "threads")
    # Absolute, so that Dask workers started elsewhere resolve the same directory.
    root = Path(out).expanduser().absolute()
    plan = plan_dataset(config)
    _prepare(root, plan)
    done = store.committed_chunks(root, plan.config_hash)
    todo = [c for c in range(plan.n_chunks) if c not in done]
    n_done_traj = sum(
        plan.chunk_range(c)[1] - plan.chunk_range(c)[0] for c in done if c < plan.n_chunks
    )
    if done and progress:
        print(
            f"softkoop data: resuming {root}: {len(done)} of {plan.n_chunks} chunks already committed, "
            f"{len(todo)} to go",
            file=sys.stderr,
        )
    bar = tqdm(
        total=plan.n_trajectories,
        initial=n_done_traj,
        unit="traj",
        disable=not progress,
        desc="generate",
        file=sys.stderr,
    )
    try:
        if client is None:
            for c in todo:
                run_chunk(root, plan, c, threads=threads, on_done=bar.update)
        else:
            from distributed import as_completed

            payload = _plan_payload(plan)
            futures = client.map(
                run_chunk,
                [str(root)] * len(todo),
                [payload] * len(todo),
                todo,
                threads=threads or 1,
                pure=False,
            )
            try:
                for fut in as_completed(futures):
                    rec = fut.result()
                    bar.update(rec["stop"] - rec["start"])
            except BaseException:
                client.cancel(futures)
                raise
    finally:
        bar.close()
    committed = store.committed_chunks(root, plan.config_hash)
    missing = sorted(set(range(plan.n_chunks)) - committed)
    if missing:
        raise store.IncompleteDatasetError(
            f"chunks {missing[:10]} of {root} have no commit record after the run"
        )
    wall = time.perf_counter() - t0
    store.atomic_write_json(
        store.complete_path(root),
        {
            "config_hash": plan.config_hash,
            "n_chunks": plan.n_chunks,
            "finished": store.utc_now(),
        },
    )
    return GenerationReport(
        path=root,
        n_trajectories=plan.n_trajectories,
        n_chunks=plan.n_chunks,
        chunks_skipped=plan.n_chunks - len(todo),
        chunks_generated=len(todo),
        wall_s=wall,
    )
