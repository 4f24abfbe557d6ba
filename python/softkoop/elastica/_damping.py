"""Damper descriptors of the Damping mixin (docs/theory/rod.md §4.2)."""
from __future__ import annotations

import numpy as np


class DamperBase:
    """Base class of dampers (PyElastica ``DamperBase``); receives ``_system``."""

    def __init__(self, *args, **kwargs):
        try:
            self._system = kwargs["_system"]
        except KeyError:
            raise KeyError(
                "Please use simulator.dampen(...).using(...) syntax to establish damping.") from None

    @property
    def system(self):
        return self._system

    def dampen_rates(self, system, time) -> None:
        """Filter velocities/angular velocities in place (overridden by built-ins)."""


class AnalyticalLinearDamper(DamperBase):
    """Exponential rate damper with three protocols (PyElastica 1.0.0, docs/theory/rod.md §4.2).

    Exactly one of: ``damping_constant`` [1/s] (deprecated), ``uniform_damping_constant``
    [1/s], or both ``translational_damping_constant`` [kg/s] and
    ``rotational_damping_constant`` [kg·m²/s]. ``time_step`` [s] must be the actual dt.
    """

    def __init__(self, time_step, **kwargs):
        super().__init__(**kwargs)
        names = ("damping_constant", "uniform_damping_constant",
                 "translational_damping_constant", "rotational_damping_constant")
        extra = sorted(set(kwargs) - set(names) - {"_system"})
        if extra:
            raise TypeError(f"AnalyticalLinearDamper: unexpected keyword argument(s) {extra}")
        given = {k: kwargs[k] for k in names if kwargs.get(k) is not None}
        if len(given) == 1 and "damping_constant" in given:
            self.protocol = "damping_constant"
        elif len(given) == 1 and "uniform_damping_constant" in given:
            self.protocol = "uniform"
        elif set(given) == {"translational_damping_constant", "rotational_damping_constant"}:
            self.protocol = "physical"
        else:
            raise ValueError(
                "AnalyticalLinearDamper usage: pass exactly one protocol with time_step=...: "
                "translational_damping_constant=... and rotational_damping_constant=..., or "
                "uniform_damping_constant=..., or (deprecated) damping_constant=...; got "
                f"{sorted(given) or 'none'}")
        dt = float(time_step)
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"AnalyticalLinearDamper: time_step must be > 0, got {time_step}")
        for k, v in given.items():
            if not np.isfinite(float(v)) or float(v) < 0.0:
                raise ValueError(f"AnalyticalLinearDamper: {k} must be >= 0, got {v}")
        self.time_step = dt
        self.constants = {k: float(v) for k, v in given.items()}


class LaplaceDissipationFilter(DamperBase):
    """Laplace filter of order ``filter_order`` on v and ω (docs/theory/rod.md §4.2)."""

    def __init__(self, filter_order, **kwargs):
        super().__init__(**kwargs)
        if isinstance(filter_order, bool) or not isinstance(filter_order, (int, np.integer)) \
                or filter_order <= 0:
            raise ValueError(
                "LaplaceDissipationFilter: invalid filter order! Filter order must be a "
                f"positive integer, got {filter_order!r}")
        self.filter_order = int(filter_order)


class RayleighDissipation(DamperBase):
    """Not supported by the C++ engine."""

    def __init__(self, *args, **kwargs):
        raise NotImplementedError(
            "softkoop.elastica: RayleighDissipation is not supported; use AnalyticalLinearDamper")


BUILTIN_DAMPERS = (AnalyticalLinearDamper, LaplaceDissipationFilter)
