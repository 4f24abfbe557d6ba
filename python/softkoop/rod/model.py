"""`RodModel`: a JSON-serialisable rod-robot configuration that builds C++ rod systems.

A model is a ``config`` dict (plain numbers, strings, lists) plus the builder of its ``kind``
(``"arm"``, ``"cantilever"``, ``"grid"``, see :mod:`softkoop.rod.presets`). Every simulation
builds a fresh :class:`softkoop._core.rod.RodSystem` from it, so a model is immutable and
safe to share between threads; ``with_overrides`` makes a modified copy.
"""

from __future__ import annotations

import copy
import json
from typing import Callable

import numpy as np

from softkoop._core import rod as _core
from softkoop._validation import as_array
from softkoop.rod.results import RodState, SimResult, _check_record

__all__ = ["RodModel", "register_builder"]

# kind -> builder(config) -> (finalized RodSystem, tracking pairs (k, 2) int array, geometry dict)
_BUILDERS: dict[str, Callable[[dict], tuple]] = {}


def register_builder(kind: str):
    """Decorator registering the system builder of a model kind."""

    def deco(fn):
        _BUILDERS[kind] = fn
        return fn

    return deco


class RodModel:
    """A rod robot: geometry, material, actuation, damping, sampling and tracking points.

    Do not construct directly; use :func:`softkoop.rod.soft_arm`,
    :func:`softkoop.rod.cantilever` or :func:`softkoop.rod.grid`.

    Attributes
    ----------
    config : dict
        JSON-serialisable parameters (``json.dumps(model.config)`` works).
    dt : float
        Internal time step [s].
    sample_dt : float
        Sampling / zero-order-hold interval [s]; ``steps_per_sample = round(sample_dt / dt)``.
    n_inputs : int
        Number of control inputs per sample.
    n_tracking, n_outputs : int
        Tracked nodes and outputs (``n_outputs = 3 * n_tracking``).
    tracking_indices : (n_tracking, 2) int array
        (rod, node) of each tracked point.
    n_rods, n_nodes : int
        Number of rods and nodes per rod (rods of a model have equal sizes).
    input_range : (float, float)
        Intended range of each input (the torque/force scales are calibrated for it).
    """

    def __init__(self, kind: str, config: dict):
        if kind not in _BUILDERS:
            raise ValueError(f"kind: unknown model kind {kind!r}; known: {sorted(_BUILDERS)}")
        self.kind = kind
        self.config = copy.deepcopy(config)
        self.config["kind"] = kind
        json.dumps(self.config)  # must stay serialisable
        system, tracking, geometry = _BUILDERS[kind](self.config)
        self._template = system
        self.tracking_indices = np.asarray(tracking, dtype=np.int64).reshape(-1, 2)
        self.geometry = geometry
        self.dt = float(self.config["dt"])
        self.sample_dt = float(self.config["sample_dt"])
        ratio = self.sample_dt / self.dt
        self.steps_per_sample = int(round(ratio))
        if self.steps_per_sample < 1 or abs(ratio - self.steps_per_sample) > 1e-6 * ratio:
            raise ValueError(
                f"sample_dt: must be a whole multiple of dt (sample_dt/dt = {ratio:.6g}); "
                "adjust sample_dt or dt"
            )
        self.n_inputs = int(system.n_inputs)
        self.n_rods = int(system.n_rods)
        self.n_tracking = int(self.tracking_indices.shape[0])
        self.n_outputs = 3 * self.n_tracking
        sizes = {system.n_elems(r) + 1 for r in range(self.n_rods)}
        self.n_nodes = sizes.pop() if len(sizes) == 1 else None
        self.n_elements = None if self.n_nodes is None else self.n_nodes - 1
        self.input_range = tuple(self.config.get("input_range", (-1.0, 1.0)))
        self._key = json.dumps(self.config, sort_keys=True)

    # ------------------------------------------------------------------ construction
    def with_overrides(self, **overrides) -> "RodModel":
        """A new model with some config entries replaced (unknown keys raise ValueError)."""
        unknown = sorted(set(overrides) - set(self.config))
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {unknown} for a {self.kind!r} model; known: {sorted(self.config)}"
            )
        cfg = copy.deepcopy(self.config)
        cfg.update(overrides)
        return RodModel(self.kind, cfg)

    def system(self) -> "_core.RodSystem":
        """A fresh finalized C++ system at the initial state (advanced use)."""
        return self._template.copy()

    def initial_state(self) -> RodState:
        """The state at t = 0."""
        return RodState(self._template, self._key)

    def _start_system(self, state, name: str = "initial_state") -> "_core.RodSystem":
        """A fresh system at ``state`` (None: t = 0), refusing snapshots of other models."""
        if state is None:
            return self._template.copy()
        if not isinstance(state, RodState):
            raise TypeError(
                f"{name}: expected a RodState (model.initial_state(), SimResult.final_state or Simulator.state), "
                f"got {type(state).__name__}"
            )
        if state._model_key is not None and state._model_key != self._key:
            theirs = json.loads(state._model_key)
            diff = sorted(
                k for k in set(theirs) | set(self.config) if theirs.get(k) != self.config.get(k)
            )
            raise ValueError(
                f"{name}: the snapshot was taken from a different model (config differs in {diff[:8]}); its "
                "material, actuation and damping would silently replace this model's. Start from a state of this "
                "model, or simulate with the model the state came from"
            )
        return state._fresh_system()

    def _check_input_range(self, U: np.ndarray, on_input_range: str, name: str = "U") -> None:
        """Warn about (or refuse) inputs outside ``input_range``, for which the model is not calibrated."""
        if on_input_range not in ("warn", "raise", "ignore"):
            raise ValueError(
                f"on_input_range: expected 'warn', 'raise' or 'ignore', got {on_input_range!r}"
            )
        if on_input_range == "ignore" or U.size == 0:
            return
        lo, hi = (float(v) for v in self.input_range)
        umin, umax = float(U.min()), float(U.max())
        slack = 1e-9 * max(1.0, hi - lo)
        if umin >= lo - slack and umax <= hi + slack:
            return
        msg = (
            f"{name}: inputs span [{umin:.4g}, {umax:.4g}], outside the model's input_range [{lo:g}, {hi:g}] for "
            "which its torque/force scales are calibrated; the rod may be driven far outside its physical range. "
            "Scale the inputs into input_range (or pass on_input_range='ignore' to run anyway)"
        )
        if on_input_range == "raise":
            raise ValueError(msg)
        import warnings

        warnings.warn(msg, RuntimeWarning, stacklevel=3)

    def stable_dt(self) -> float:
        """Stability estimate [s], joint stiffness included (docs/theory/rod.md §9)."""
        return float(self._template.stable_dt())

    def check_dt(self, allow_unstable_dt: bool | None = None) -> None:
        """Raise ValueError if dt exceeds the stability estimate (unless allowed).

        The estimate bounds the explicit steppers only: with ``stepper="implicit"`` (A-stable)
        dt is the largest step and limited by accuracy alone, so nothing is checked.
        """
        if self.config.get("stepper") == "implicit":
            return
        allow = (
            self.config.get("allow_unstable_dt", False)
            if allow_unstable_dt is None
            else allow_unstable_dt
        )
        est = self.stable_dt()
        if self.dt > est and not allow:
            raise ValueError(
                f"dt = {self.dt:.4g} s exceeds the stability estimate {est:.4g} s "
                "(dt_max ≈ [(c/dl)² + (c_s/r)² + joint terms]^(-1/2)); lower dt, or pass "
                "allow_unstable_dt=True to run anyway"
            )

    # ------------------------------------------------------------------ simulation
    def _schedule(self, U, name: str = "U", batch: bool = False) -> np.ndarray:
        nd = 3 if batch else 2
        arr = as_array(U, name, ndim=nd)
        if arr.shape[-1] != self.n_inputs:
            want = "(B, T, n_inputs)" if batch else "(T, n_inputs)"
            raise ValueError(
                f"{name}: expected shape {want} with n_inputs = {self.n_inputs}, got {arr.shape}"
            )
        if batch and arr.shape[0] == 0:
            raise ValueError(
                f"{name}: the batch is empty (shape {arr.shape}); pass at least one schedule (B >= 1)"
            )
        return arr

    def _shape_nodes(self, a: np.ndarray | None, lead: int, per: str) -> np.ndarray | None:
        """(.., total, ...) -> per-rod layout (see SimResult)."""
        if a is None:
            return None
        if self.n_rods == 1 or self.n_nodes is None:
            return a
        n = self.n_nodes if per == "nodes" else self.n_nodes - 1
        return a.reshape(a.shape[:lead] + (self.n_rods, n) + a.shape[lead + 1 :])

    def simulate(
        self,
        U,
        *,
        record=("tracking",),
        initial_state: RodState | None = None,
        allow_unstable_dt: bool | None = None,
        progress: Callable | None = None,
        on_input_range: str = "warn",
    ) -> SimResult:
        """Simulate under a zero-order-hold input schedule.

        Parameters
        ----------
        U : array (T, n_inputs)
            Input per sample interval (held for ``steps_per_sample`` steps).
        record : iterable of str
            Any of "tracking" (always recorded), "positions", "velocities", "directors".
        initial_state : RodState, optional
            Start from this snapshot (default: the model's initial state at t = 0).
        allow_unstable_dt : bool, optional
            Run even if dt exceeds the stability estimate.
        progress : callable(done, total) -> bool | None, optional
            Called every few samples; return False to stop (raises softkoop.Interrupted).
            Ctrl-C stops the run (KeyboardInterrupt) with or without it.
        on_input_range : {"warn", "raise", "ignore"}
            What to do when U leaves :attr:`input_range`: a RuntimeWarning, a ValueError, or
            nothing.

        Returns
        -------
        SimResult
            T+1 samples (t = 0 included).

        Raises
        ------
        TypeError
            ``initial_state`` is not a RodState.
        ValueError
            Bad shapes, ``initial_state`` from a different model, dt above the stability
            estimate, or inputs outside ``input_range`` with ``on_input_range="raise"``.
        softkoop.SimulationDiverged
            Non-finite state or non-physical growth (element stretch, node speed; see
            ``softkoop/rod/simulate.hpp``), naming the step, time and rod.
        """
        Uc = self._schedule(U)
        pos, vel, dirs = _check_record(record)
        self._check_input_range(Uc, on_input_range)
        self.check_dt(allow_unstable_dt)
        sys = self._start_system(initial_state)
        out = _core.simulate(
            sys,
            Uc,
            self.steps_per_sample,
            self.dt,
            self.tracking_indices,
            pos,
            vel,
            dirs,
            self.config.get("stepper", "PositionVerlet"),
            progress,
        )
        tracking = out["tracking"]
        return SimResult(
            t=out["t"],
            tracking=tracking,
            y=tracking.reshape(tracking.shape[0], -1),
            final_state=RodState(sys, self._key),
            positions=self._shape_nodes(out.get("positions"), 1, "nodes"),
            velocities=self._shape_nodes(out.get("velocities"), 1, "nodes"),
            directors=self._shape_nodes(out.get("directors"), 1, "elems"),
            implicit_stats=out.get("implicit_stats"),
        )

    def simulator(self, *, allow_unstable_dt: bool | None = None):
        """A stateful closed-loop plant (see :class:`softkoop.rod.Simulator`)."""
        from softkoop.rod.simulator import Simulator

        return Simulator(self, allow_unstable_dt=allow_unstable_dt)

    def rest_positions(self) -> list[np.ndarray]:
        """Initial node positions of every rod, a list of (n_nodes, 3) arrays."""
        return [np.array(self._template.position(r)) for r in range(self.n_rods)]

    def plot_segments(self, positions=None) -> list[np.ndarray]:
        """Polylines to draw the robot: one (n_nodes, 3) array per rod.

        ``positions`` may be one sample of :attr:`SimResult.positions` (per-rod layout); by
        default the rest configuration is used.
        """
        if positions is None:
            return self.rest_positions()
        p = np.asarray(positions, dtype=np.float64)
        if self.n_rods == 1:
            return [p.reshape(-1, 3)]
        if p.ndim == 3:
            return [p[r] for r in range(p.shape[0])]
        out, i = [], 0
        for r in range(self.n_rods):
            n = self._template.n_elems(r) + 1
            out.append(p[i : i + n])
            i += n
        return out

    def __repr__(self) -> str:
        return (
            f"RodModel(kind={self.kind!r}, n_rods={self.n_rods}, n_nodes={self.n_nodes}, "
            f"n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, dt={self.dt:g}, "
            f"sample_dt={self.sample_dt:g})"
        )
