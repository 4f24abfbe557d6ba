"""Damper descriptors of the Damping mixin (docs/theory/rod.md §4.2)."""

from __future__ import annotations

import numpy as np

from ._errors import unsupported


class DamperBase:
    """Base class of dampers (PyElastica ``DamperBase``); receives ``_system``."""

    def __init__(self, *args, **kwargs):
        try:
            self._system = kwargs["_system"]
        except KeyError:
            raise KeyError(
                "Please use simulator.dampen(...).using(...) syntax to establish damping."
            ) from None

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
        names = (
            "damping_constant",
            "uniform_damping_constant",
            "translational_damping_constant",
            "rotational_damping_constant",
        )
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
                f"{sorted(given) or 'none'}"
            )
        dt = float(time_step)
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"AnalyticalLinearDamper: time_step must be > 0, got {time_step}")
        for k, v in given.items():
            if not np.isfinite(float(v)) or float(v) < 0.0:
                raise ValueError(f"AnalyticalLinearDamper: {k} must be >= 0, got {v}")
        self.time_step = dt
        self.constants = {k: float(v) for k, v in given.items()}

    def dampen_rates(self, system, time=np.float64(0.0)) -> None:
        """Damp ``system``'s velocities and angular velocities once, in place (PyElastica's
        ``dampen_rates``; the engine applies the same factors inside its time loop).

        Used once at finalize, where PyElastica's constraint finalisation runs the dampers."""
        k, dt = self.constants, self.time_step
        mass = system.mass
        inv_moi = np.diagonal(system.inv_mass_second_moment_of_inertia).T
        if self.protocol == "damping_constant":
            system.velocity_collection *= np.exp(-k["damping_constant"] * dt)
            if getattr(system, "ring_rod_flag", False):
                element_mass = mass  # a ring has one node per element (PyElastica)
            else:
                element_mass = 0.5 * (mass[1:] + mass[:-1])
                element_mass[0] += 0.5 * mass[0]
                element_mass[-1] += 0.5 * mass[-1]
            rot = np.exp(-k["damping_constant"] * dt * element_mass * inv_moi)
            system.omega_collection *= np.power(rot, system.dilatation)
        elif self.protocol == "uniform":
            c = np.exp(-k["uniform_damping_constant"] * dt)
            system.velocity_collection *= c
            system.omega_collection *= c
        else:
            system.velocity_collection *= np.exp(-k["translational_damping_constant"] / mass * dt)
            rot = np.exp(-k["rotational_damping_constant"] * inv_moi * dt)
            system.omega_collection *= np.power(rot, system.dilatation)


class LaplaceDissipationFilter(DamperBase):
    """Laplace filter of order ``filter_order`` on v and ω (docs/theory/rod.md §4.2)."""

    def __init__(self, filter_order, **kwargs):
        super().__init__(**kwargs)
        if (
            isinstance(filter_order, bool)
            or not isinstance(filter_order, (int, np.integer))
            or filter_order <= 0
        ):
            raise ValueError(
                "LaplaceDissipationFilter: invalid filter order! Filter order must be a "
                f"positive integer, got {filter_order!r}"
            )
        self.filter_order = int(filter_order)

    def dampen_rates(self, system, time=np.float64(0.0)) -> None:
        """Filter ``system``'s velocities and angular velocities once, in place (PyElastica's
        ``nb_filter_rate`` on each; the engine applies the same filter inside its time loop).

        Used once at finalize, where PyElastica's constraint finalisation runs the dampers."""
        for rates in (system.velocity_collection, system.omega_collection):
            term = np.array(rates, dtype=np.float64)
            for _ in range(self.filter_order):
                term[..., 1:-1] = (-term[..., 2:] - term[..., :-2] + 2.0 * term[..., 1:-1]) / 4.0
                term[..., 0] = 0.0
                term[..., -1] = 0.0
            rates[...] = rates - term


class RayleighDissipation(DamperBase):
    """Not supported by the C++ engine."""

    def __init__(self, *args, **kwargs):
        raise unsupported(
            "softkoop.elastica: RayleighDissipation is not supported; use AnalyticalLinearDamper"
        )


BUILTIN_DAMPERS = (AnalyticalLinearDamper, LaplaceDissipationFilter)
