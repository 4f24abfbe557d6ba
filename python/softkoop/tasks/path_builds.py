"""The path identifications of a suite's tasks, built once per (seed, rounds, task), in worker
processes when asked, and the task controller of each build.

A path option's local model comes from closed-loop identification rounds along a path from
rest to the task's reference (:func:`softkoop.tasks.robustness_models.path_local_data`, on
:func:`softkoop.path_identification.path_identification`): many closed-loop runs per task, whose
cost is the controller's Python time per sample. The options that share the same rounds
(``PATH_IDENTIFICATION_OF``) build their task controllers on one build. Builds of different
tasks are independent and seeded (step k, run i of a path draws from
``numpy.random.default_rng([seed, k, i])``), so :class:`PathBuilds` can run them in parallel
processes: every build, in this process or in a worker, runs with one BLAS thread, so its
results do not depend on where it ran.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from softkoop._validation import positive_int
from softkoop.tasks.robustness_models import (
    PATH_IDENTIFICATION_OF,
    PATH_OPTIONS,
    path_controller,
    path_local_data,
)

__all__ = [
    "PathBuild",
    "PathBuilds",
    "build_path",
    "path_rounds",
    "path_task_controller",
]


def path_rounds(option: str) -> str:
    """The option whose identification rounds the path option ``option`` runs (itself, or the
    option it shares them with, ``PATH_IDENTIFICATION_OF``)."""
    if option not in PATH_OPTIONS:
        raise ValueError(f"option: expected one of {PATH_OPTIONS}, got {option!r}")
    return PATH_IDENTIFICATION_OF.get(option, option)


@dataclass
class PathBuild:
    """One task's path identification.

    data : (Ys, Us), the local windows of the last accepted step's model (the open-loop data
    when no step was accepted); result : the
    :class:`~softkoop.path_identification.PathIdentification` (its ``model`` is None when it
    was built in a worker process: the task controller refits it from ``data``); via : the
    path's last accepted shape short of the reference (p,) [m] or None; build_s : wall time of
    the build [s]; rounds : the option whose rounds were run; fell_back : True when no step
    was accepted and ``data`` is the open-loop data.
    """

    data: tuple
    result: object
    via: np.ndarray | None
    build_s: float
    rounds: str
    fell_back: bool = False

    def summary(self) -> dict:
        """The build's figures for a suite record: reached α, steps tried, build time [s],
        and whether the controller fell back to the open-loop data."""
        return {
            "path_reached_alpha": float(self.result.reached_alpha),
            "path_steps": len(self.result.steps),
            "path_build_s": float(self.build_s),
            "path_fell_back": bool(self.fell_back),
        }


def build_path(
    rod_model,
    data,
    reference,
    seed: int,
    *,
    option: str,
    delays: int,
    degree: int,
    settings: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> PathBuild:
    """The path identification of one task in this process (one BLAS thread).

    ``rod_model`` the plant; ``data`` = (Ys, Us) the task-agnostic open-loop data; ``reference``
    (p,) [m] the task's reference; ``seed`` the path's seed; ``option`` a path option (its
    rounds, :func:`path_rounds`, are run); ``delays``, ``degree`` the EDMD dictionary of the
    local models; ``settings`` keyword arguments of
    :func:`~softkoop.path_identification.path_identification` (default: its defaults);
    ``progress(message)`` after each path step."""
    from softkoop.edmd import EDMD

    rounds = path_rounds(option)
    tic = time.perf_counter()
    with threadpool_limits(limits=1):
        local, res, via = path_local_data(
            EDMD(delays=delays, degree=degree),  # unfitted: it carries the dictionary
            rod_model,
            data,
            np.asarray(reference, dtype=float).ravel(),
            int(seed),
            option=rounds,
            progress=progress,
            settings=settings,
        )
    return PathBuild(
        data=local,
        result=res,
        via=via,
        build_s=time.perf_counter() - tic,
        rounds=rounds,
        fell_back=not res.Y,
    )


def _build_in_worker(kind, config, data, reference, seed, **kw):
    """:func:`build_path` (keyword arguments ``kw``) in a worker process: the plant is rebuilt
    from its kind and config (a RodModel does not pickle) and the result's model, a compiled
    object, is left out."""
    from softkoop.rod.model import RodModel

    build = build_path(RodModel(kind, config), data, reference, seed, **kw)
    build.result.model = None
    return build


class PathBuilds:
    """Path identifications of several tasks, started at construction and collected by
    :meth:`result`: with ``processes`` > 1 they run in that many worker processes (spawned)
    while the caller goes on with other work; with 1 they run in :meth:`result`.

    ``jobs`` = ``{key: (data, reference, seed)}`` (arguments of :func:`build_path`; a key is
    e.g. the task), submitted in the order given (put the longest first); ``option``,
    ``delays``, ``degree``, ``settings`` as for :func:`build_path`. With worker processes the
    plant must be a :class:`softkoop.rod.RodModel` (a worker rebuilds it from its kind and
    config), and the prior-centred option, whose model cannot be refitted from its data, is
    refused. The workers are spawned (they import the caller's main module): a script that
    uses ``processes`` > 1 must guard its top-level code with ``if __name__ == "__main__":``.
    A worker's warning that its build fell back to the open-loop data is repeated in this
    process by :meth:`result`, naming the build's key and seed."""

    def __init__(
        self,
        rod_model,
        jobs: dict,
        *,
        option: str,
        delays: int,
        degree: int,
        processes: int = 1,
        settings: dict | None = None,
    ):
        self.processes = positive_int(processes, "processes")
        self.rounds = path_rounds(option)
        self.rod_model, self.jobs = rod_model, dict(jobs)
        self._kw = dict(option=self.rounds, delays=delays, degree=degree, settings=settings)
        self._pool, self._futures = None, {}
        if self.processes == 1 or len(self.jobs) <= 1:
            return
        from softkoop.rod.model import RodModel

        if not isinstance(rod_model, RodModel):
            raise TypeError(
                "processes: worker processes rebuild the plant from a softkoop.rod.RodModel's "
                f"kind and config; got a {type(rod_model).__name__}; use processes=1 for it"
            )
        if self.rounds == "kinematic_path_prior":
            raise ValueError(
                "processes: the kinematic_path_prior rounds keep a prior-centred model that a "
                "worker cannot return; use processes=1"
            )
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(
            max_workers=min(self.processes, len(self.jobs)),
            # spawned: no fork of a process that holds BLAS or torch threads
            mp_context=mp.get_context("spawn"),
        )
        for key, (data, reference, seed) in self.jobs.items():
            self._futures[key] = self._pool.submit(
                _build_in_worker,
                rod_model.kind,
                rod_model.config,
                data,
                np.asarray(reference, dtype=float).ravel(),
                int(seed),
                **self._kw,
            )

    def cancel(self) -> None:
        """Drop the builds not started yet and terminate the worker processes, builds in
        flight included, without waiting for them (e.g. when the job fails in another stage);
        the builds' results are then unavailable."""
        if self._pool is None:
            return
        pool, self._pool = self._pool, None
        terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            terminate()
            return
        # Before 3.14 the executor has no public way to stop a running task: terminate its
        # processes (SIGTERM) after dropping the queued builds.
        workers = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in workers:
            proc.terminate()
        # the executor's own thread reaps broken workers too: a join can return before this
        # process has seen the exit, so wait until each worker is seen gone (SIGKILL at last)
        deadline = time.monotonic() + 5.0
        for proc in workers:
            while proc.is_alive() and time.monotonic() < deadline:
                proc.join(timeout=0.05)
        for proc in workers:
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=1.0)

    def result(self, on_done: Callable[[object, PathBuild], None] | None = None) -> dict:
        """``{key: PathBuild}`` in the order of the jobs, once every build is done;
        ``on_done(key, build)`` is called as each finishes (e.g. a progress bar). A build that
        raised raises here, after the other builds are terminated (:meth:`cancel`)."""
        out = {}
        if self._pool is None and self._futures:
            raise RuntimeError("result: the builds were cancelled; start new PathBuilds")
        if self._pool is None:
            for key, (data, reference, seed) in self.jobs.items():
                out[key] = build_path(self.rod_model, data, reference, seed, **self._kw)
                if on_done is not None:
                    on_done(key, out[key])
            return out
        from concurrent.futures import as_completed

        keys = {fut: key for key, fut in self._futures.items()}
        try:
            for fut in as_completed(keys):
                key = keys[fut]
                out[key] = fut.result()
                if out[key].fell_back:  # the worker's own warning stays in the worker
                    warnings.warn(
                        f"PathBuilds: build {key!r} (seed {self.jobs[key][2]}): no step of the "
                        "path identification was accepted; its controller falls back to the "
                        "open-loop data",
                        UserWarning,
                        stacklevel=2,
                    )
                if on_done is not None:
                    on_done(key, out[key])
        except BaseException:
            self.cancel()  # the other builds would only be waited for
            raise
        self._pool.shutdown()
        return {key: out[key] for key in self.jobs}


def path_task_controller(
    build: PathBuild, *, rod_model, reference, option: str, delays: int, degree: int
):
    """The task controller of the path option ``option`` on ``build`` (a
    :class:`softkoop.path_approach.PathApproach` around the option's controller,
    :func:`~softkoop.tasks.robustness_models.path_controller`): its model is refitted from the
    build's data with the dictionary ``delays``, ``degree`` and one BLAS thread, as
    the rounds fitted it; the prior-centred option uses the build's model itself."""
    if path_rounds(option) != build.rounds:
        raise ValueError(
            f"build: it ran the {build.rounds} rounds, option {option!r} needs "
            f"{path_rounds(option)}"
        )
    from softkoop.edmd import EDMD

    model = None
    if option == "kinematic_path_prior":
        model = build.result.model
        if model is None:
            raise ValueError(
                "build: the prior-centred option needs the build's model (built in a worker "
                "process, it has none); build it with processes=1"
            )
    with threadpool_limits(limits=1):
        return path_controller(
            EDMD(delays=delays, degree=degree),
            build.data,
            rod_model=rod_model,
            reference=np.asarray(reference, dtype=float).ravel(),
            via=build.via,
            option=option,
            model=model,
        )
