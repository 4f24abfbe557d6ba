"""Cosserat-rod soft robots on the C++ engine (PyElastica 1.0.0 semantics).

Presets build a :class:`RodModel` (a JSON-serialisable config that builds C++ rod systems)::

    import softkoop.rod as rod
    arm = rod.soft_arm()                       # thesis arm, 10 inputs, 18 outputs
    res = arm.simulate(U)                      # U (T, 10) held per 0.01 s sample
    res.y.shape                                # (T + 1, 18)
    batch = rod.simulate_batch(arm, U_batch)   # (B, T, 10) -> y (B, T + 1, 18), threads, no GIL
    sim = arm.simulator(); y = sim.step_sample(u)
    y_ss = rod.steady_state(arm, u)            # tracked positions at rest under constant u
    g = rod.grid(4)                            # 40 rods, 40 inputs, 720 outputs

The raw engine is :class:`RodSystem` (``softkoop._core.rod``): rods from explicit arrays,
forcings, boundary conditions, dampers and joints by rod index, ``step(dt)``, live state
views; the PyElastica-compatible front end compiles onto it.

A long rod's step can run over two threads by element ranges, with bit-identical results
(docs/elastica.md, "One long rod over two cores"): :func:`set_element_split` (``'off'``, the
default, ``'auto'`` or ``'on'``; or the environment variable ``SOFTKOOP_ROD_SPLIT``) and
:func:`element_split`.
"""

from __future__ import annotations

from softkoop._core.rod import (
    RodSystem,
    element_split,
    element_split_active,
    element_split_min_elements,
    element_split_stats,
    set_element_split,
)
from softkoop.rod.model import RodModel
from softkoop.rod.presets import arm_tracking_nodes, cantilever, grid, soft_arm
from softkoop.rod.results import BatchResult, RodState, SimResult
from softkoop.rod.simulator import Simulator, simulate_batch, stable_dt, steady_state

__all__ = [
    "RodSystem",
    "RodModel",
    "RodState",
    "SimResult",
    "BatchResult",
    "Simulator",
    "soft_arm",
    "cantilever",
    "grid",
    "simulate_batch",
    "steady_state",
    "stable_dt",
    "arm_tracking_nodes",
    "element_split",
    "set_element_split",
    "element_split_min_elements",
    "element_split_active",
    "element_split_stats",
]
