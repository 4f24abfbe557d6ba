"""Closed-loop plant, batch simulation and steady states on top of :class:`RodModel`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from softkoop._core import rod as _core
from softkoop._validation import as_array, positive_float
from softkoop.rod.results import BatchResult, RodState, _check_record

if TYPE_CHECKING:  # annotations only: RodModel.simulator() imports this module
    from softkoop.rod.model import RodModel

__all__ = ["Simulator", "simulate_batch", "steady_state", "stable_dt"]


class Simulator:
    """Stateful physics plant for closed-loop control (MPC on the rod).

    >>> sim = model.simulator()
    >>> y = sim.step_sample(u)          # hold u for one sample interval, return outputs

    Attributes
    ----------
    y : (n_outputs,) current outputs (tracked positions, flattened).
    t : current time [s].
    state : :class:`RodState` snapshot (a copy; pass to ``reset`` to return to it).
    """

    def __init__(self, model: RodModel, *, allow_unstable_dt: bool | None = None):
        model.check_dt(allow_unstable_dt)
        self.model = model
        self._system = model.system()
        self._tracking = model.tracking_indices
        self._implicit = self._implicit_stepper()

    def _implicit_stepper(self):
        # One implicit stepper per system, kept across samples: it carries the factored
        # Jacobian and the adaptive step from one sample to the next.
        if self.model.config.get("stepper") != "implicit":
            return None
        return _core.ImplicitStepper(self._system)

    def reset(self, state: RodState | None = None) -> np.ndarray:
        """Return to the initial state (or to ``state``); returns the outputs there."""
        self._system = self.model._start_system(state, "state")
        self._implicit = self._implicit_stepper()
        return self.y

    @property
    def implicit_stats(self) -> dict | None:
        """With ``stepper="implicit"``: the stepper's counters since the last reset."""
        return None if self._implicit is None else self._implicit.stats

    def step_sample(self, u) -> np.ndarray:
        """Advance one sample interval holding input ``u`` (n_inputs,); return y (n_outputs,)."""
        uu = as_array(u, "u", shape=(self.model.n_inputs,))
        out = _core.simulate(
            self._system,
            uu.reshape(1, -1),
            self.model.steps_per_sample,
            self.model.dt,
            self._tracking,
            False,
            False,
            False,
            self.model.config.get("stepper", "PositionVerlet"),
            None,
            self._implicit,
        )
        return out["tracking"][-1].reshape(-1)

    @property
    def y(self) -> np.ndarray:
        return self.tracking.reshape(-1)

    @property
    def tracking(self) -> np.ndarray:
        """(n_tracking, 3) current tracked positions."""
        pts = [self._system.position(int(r))[int(n)] for r, n in self._tracking]
        return np.array(pts).reshape(-1, 3)

    @property
    def t(self) -> float:
        return float(self._system.time)

    @property
    def state(self) -> RodState:
        return RodState(self._system, self.model._key)

    def max_speed(self) -> float:
        """Largest node speed over all rods [m/s]."""
        return max(
            float(np.max(np.linalg.norm(self._system.velocity(r), axis=1)))
            for r in range(self.model.n_rods)
        )


def stable_dt(model: RodModel) -> float:
    """Stability estimate of ``model`` [s], joint stiffness included (docs/theory/rod.md §9)."""
    return model.stable_dt()


def _progress_callback(progress, total: int):
    """progress=True -> a tqdm bar; a callable is used as is; False/None -> nothing."""
    if progress is None or progress is False:
        return None, None
    if callable(progress):
        return progress, None
    from tqdm.auto import tqdm

    bar = tqdm(total=total, desc="rod batch", unit="traj")

    def cb(done, _total):
        bar.update(done - bar.n)

    return cb, bar


def simulate_batch(
    model: RodModel,
    U,
    *,
    threads: int | None = None,
    progress=True,
    record=("tracking",),
    initial_state: RodState | None = None,
    allow_unstable_dt: bool | None = None,
    on_input_range: str = "warn",
) -> BatchResult:
    """Simulate B independent trajectories in parallel C++ threads (GIL released).

    Parameters
    ----------
    model : RodModel
    U : array (B, T, n_inputs)
        One zero-order-hold schedule per trajectory.
    threads : int, optional
        Worker threads (default: all cores). Results are identical for any thread count.
    progress : bool or callable(done, total)
        True shows a tqdm bar. Ctrl-C cancels cleanly (KeyboardInterrupt).
    record : iterable of str
        As in :meth:`RodModel.simulate`.
    initial_state : RodState, optional
        Common initial state (default: the model's t = 0 state).
    on_input_range : {"warn", "raise", "ignore"}
        As in :meth:`RodModel.simulate`.

    Returns
    -------
    BatchResult
        ``y`` (B, T+1, n_outputs), ``tracking`` (B, T+1, n_tracking, 3), ``t`` (B, T+1), and
        the requested records with a leading batch axis; with ``stepper="implicit"`` also
        ``implicit_stats``, one counter dict per trajectory (keys as in
        :attr:`SimResult.implicit_stats`).
    """
    Uc = model._schedule(U, batch=True)
    pos, vel, dirs = _check_record(record)
    model._check_input_range(Uc, on_input_range)
    model.check_dt(allow_unstable_dt)
    if threads is None:
        threads = 0
    elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"threads: expected a positive integer or None, got {threads!r}")
    proto = model._start_system(initial_state)
    cb, bar = _progress_callback(progress, Uc.shape[0])
    try:
        out = _core.simulate_batch(
            proto,
            Uc,
            model.steps_per_sample,
            model.dt,
            model.tracking_indices,
            pos,
            vel,
            dirs,
            model.config.get("stepper", "PositionVerlet"),
            int(threads),
            cb,
        )
    finally:
        if bar is not None:
            bar.close()
    tr = out["tracking"]
    return BatchResult(
        t=out["t"],
        tracking=tr,
        y=tr.reshape(tr.shape[0], tr.shape[1], -1),
        positions=model._shape_nodes(out.get("positions"), 2, "nodes"),
        velocities=model._shape_nodes(out.get("velocities"), 2, "nodes"),
        directors=model._shape_nodes(out.get("directors"), 2, "elems"),
        implicit_stats=out.get("implicit_stats"),
    )


def steady_state(
    model: RodModel,
    u,
    *,
    t_max: float = 10.0,
    tol: float = 1e-4,
    min_time: float = 0.1,
    return_result: bool = False,
):
    """Tracked positions at rest under a constant input (damped dynamics until still).

    Runs the model from its initial state holding ``u`` until the largest node speed stays
    below ``tol`` [m/s] (checked each sample after ``min_time``) or ``t_max`` [s] elapses.

    Returns
    -------
    (n_tracking, 3) array, or ``(tracking, info)`` when ``return_result`` is True, with
    ``info`` a dict of "time", "max_speed", "converged" and "state". Raises RuntimeError if the run
    has not settled by ``t_max`` and ``return_result`` is False.
    """
    uu = as_array(u, "u", shape=(model.n_inputs,))
    t_max = positive_float(t_max, "t_max")
    tol = positive_float(tol, "tol")
    sim = Simulator(model)
    n_max = int(np.ceil(t_max / model.sample_dt))
    speed = np.inf
    for _ in range(n_max):
        sim.step_sample(uu)
        if sim.t >= min_time:
            speed = sim.max_speed()
            if speed < tol:
                break
    converged = speed < tol
    if return_result:
        return sim.tracking, {
            "time": sim.t,
            "max_speed": speed,
            "converged": converged,
            "state": sim.state,
        }
    if not converged:
        raise RuntimeError(
            f"steady_state: not at rest after t_max = {t_max} s (max speed {speed:.3g} m/s > tol {tol:g}); "
            "increase t_max or damping, or loosen tol"
        )
    return sim.tracking
