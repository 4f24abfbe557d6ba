"""Result containers and state snapshots of rod simulations."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from softkoop._core import rod as _core

__all__ = ["RECORDABLE", "RodState", "SimResult", "BatchResult"]

# What simulate / simulate_batch can record besides the tracking points (always recorded).
RECORDABLE = ("tracking", "positions", "velocities", "directors")


def _check_record(record: Iterable[str]) -> tuple[bool, bool, bool]:
    """(positions, velocities, directors) flags of a ``record`` argument; unknown entries raise."""
    if isinstance(record, str):
        record = (record,)
    rec = tuple(record)
    bad = [r for r in rec if r not in RECORDABLE]
    if bad:
        raise ValueError(f"record: unknown entries {bad}; choose from {list(RECORDABLE)}")
    return "positions" in rec, "velocities" in rec, "directors" in rec


class RodState:
    """Opaque, copyable snapshot of a whole rod system (state, time, actuator caches).

    Obtained from :attr:`SimResult.final_state` or :attr:`Simulator.state`; pass it back as
    ``initial_state`` to continue a run exactly where it stopped. Snapshots are independent
    copies: stepping a simulator never changes a snapshot taken earlier.
    """

    __slots__ = ("_system", "_model_key")

    def __init__(self, system: "_core.RodSystem", model_key: str | None = None):
        self._system = system.copy()
        # The canonical config of the RodModel that made the snapshot (None: unknown), so a model
        # can refuse a state whose material, actuation and damping are another model's.
        self._model_key = model_key

    @property
    def time(self) -> float:
        """Simulation time of the snapshot [s]."""
        return float(self._system.time)

    def positions(self, rod: int = 0) -> np.ndarray:
        """Node positions (n_nodes, 3) [m] of one rod (a copy)."""
        return np.array(self._system.position(rod))

    def velocities(self, rod: int = 0) -> np.ndarray:
        """Node velocities (n_nodes, 3) [m/s] of one rod (a copy)."""
        return np.array(self._system.velocity(rod))

    def directors(self, rod: int = 0) -> np.ndarray:
        """Directors (n_elems, 3, 3), rows d1, d2, d3, of one rod (a copy)."""
        return np.array(self._system.director(rod))

    def copy(self) -> "RodState":
        return RodState(self._system, self._model_key)

    __copy__ = copy

    def __deepcopy__(self, memo) -> "RodState":
        return RodState(self._system, self._model_key)

    def _fresh_system(self) -> "_core.RodSystem":
        return self._system.copy()

    def __repr__(self) -> str:
        return f"RodState(t={self.time:.6g} s, n_rods={self._system.n_rods})"


@dataclass
class SimResult:
    """One simulated trajectory, T+1 samples (t = 0 included).

    Attributes
    ----------
    t : (T+1,) sample times [s].
    tracking : (T+1, n_tracking, 3) tracked node positions [m] (lab frame).
    y : (T+1, n_outputs) outputs = ``tracking`` flattened row-major (x0, y0, z0, x1, ...).
    positions, velocities : node fields when recorded; (T+1, n_nodes, 3) for a single rod,
        (T+1, n_rods, n_nodes, 3) for systems of equal rods (grids), else
        (T+1, total_nodes, 3) with rods concatenated.
    directors : (T+1, n_elems, 3, 3) (rows d1, d2, d3), same rod convention, when recorded.
    final_state : :class:`RodState` after the last sample.
    implicit_stats : dict, only with ``stepper="implicit"``: accepted ``steps``, ``rejected``
        attempts, ``newton_iterations``, ``jacobians``, ``residuals`` and the smallest accepted
        step ``min_dt`` [s] (the stepper halves dt when Newton fails and grows it back).
    """

    t: np.ndarray
    tracking: np.ndarray
    y: np.ndarray
    final_state: RodState | None = None
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    directors: np.ndarray | None = None
    implicit_stats: dict | None = None


@dataclass
class BatchResult:
    """B simulated trajectories; arrays as in :class:`SimResult` with a leading batch axis."""

    t: np.ndarray
    tracking: np.ndarray
    y: np.ndarray
    positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    directors: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    #: with ``stepper="implicit"``: one counter dict per trajectory (as SimResult.implicit_stats)
    implicit_stats: list | None = None

    def __len__(self) -> int:
        return int(self.y.shape[0])
