"""`BaseSystemCollection` and the feature mixins (PyElastica 1.0.0 ``elastica.modules``).

The description is recorded exactly as PyElastica does (forcings and connections in one FIFO
``synchronize`` list; constraints and dampers sorted by rod index at finalize). `finalize()`
hands it to `_compile.compile_simulator`, which builds the C++ engine; from then on rods are
live views of the engine state and the stepper runs the time loop in C++.
"""

from __future__ import annotations

import weakref
from collections.abc import MutableSequence

import numpy as np

from ._contact import Contact
from ._errors import DOCS_PAGE, FinalizeError, UsageValueError, unsupported
from ._held_steps import run_at_release
from ._mixins import CallBacks, Connections, Constraints, Damping, Forcing
from ._rigid_bodies import RigidBody
from ._rod import CosseratRod
from ._surfaces import Plane


class BaseSystemCollection(MutableSequence):
    """Container of systems (rods) plus the registered features; derive your simulator from it
    and the mixins you need, exactly as with PyElastica::

        class Sim(BaseSystemCollection, Constraints, Forcing, Damping, CallBacks):
            pass
    """

    def __init__(self):
        self._systems: list = []
        self._synchronize: list = []  # (kind, proxy) in registration order
        self._constraint_list: list = []
        self._damper_list: list = []
        self._callback_list: list = []
        self._finalized = False
        self._compiled = None
        self.allowed_sys_types = (CosseratRod,)
        super().__init__()

    # ---- MutableSequence ----
    def _check_type(self, system) -> bool:
        if not isinstance(system, (CosseratRod, Plane, RigidBody)):
            name = type(system).__name__
            raise unsupported(
                f"softkoop.elastica: systems of type {name} are not supported (only "
                "softkoop.elastica.CosseratRod straight rods, Plane surfaces and "
                "Cylinder/Sphere rigid bodies; pyelastica objects cannot be added)"
            )
        missing = [m for m in system.REQUISITE_MODULES if not isinstance(self, m)]
        if missing:  # a ring rod needs Constraints (its periodic boundary is one), as in PyElastica
            raise RuntimeError(
                f"The system {type(system).__name__} requires the following modules: "
                f"{[m.__name__ for m in missing]}; add them to the simulator's base classes"
            )
        return True

    def _check_open(self, what: str) -> None:
        if self._finalized:
            raise FinalizeError(
                f"{type(self).__name__}.{what}: the simulator is finalized; "
                "add everything before finalize()"
            )

    def __len__(self):
        return len(self._systems)

    def __getitem__(self, idx):
        return self._systems[idx]

    def __delitem__(self, idx):
        self._check_open("__delitem__")
        del self._systems[idx]

    def __setitem__(self, idx, system):
        self._check_open("__setitem__")
        self._check_type(system)
        self._systems[idx] = system

    def insert(self, idx, system):
        self._check_open("insert")
        self._check_type(system)
        if any(s is system for s in self._systems):
            raise UsageValueError(f"{type(self).__name__}.append: this rod was already added")
        self._systems.insert(idx, system)

    def __str__(self):
        return str(self._systems)

    def systems(self):
        """Iterate over the systems."""
        yield from self._systems

    def get_system_index(self, system) -> int:
        """Index of ``system`` in the collection (ValueError if it was never appended)."""
        n = len(self._systems)
        if isinstance(system, (int, np.integer)) and not isinstance(system, bool):
            if not -n <= system < n:
                raise UsageValueError(
                    f"system index {system} exceeds number of registered systems ({n})"
                )
            return int(system)
        self._check_type(system)
        for i, s in enumerate(self._systems):
            if s is system:
                return i
        raise ValueError(f"System {system} was not found, did you append it to the system?")

    # ---- life cycle ----
    def finalize(self) -> None:
        """Compile the description into the C++ engine, apply the constraints once and call
        every callback at (time 0, step 0)."""
        if self._finalized:
            raise FinalizeError("The finalize cannot be called twice.")
        from ._compile import compile_simulator

        self._compiled = compile_simulator(
            self, damp_at_finalize=_dampers_run_at_finalize(type(self))
        )
        self._finalized = True
        self._compiled.allow_held_steps()
        if self._compiled.holds_steps:  # steps held when the simulator goes still run
            weakref.finalize(self, run_at_release, self._compiled.engine)
        self._compiled.apply_callbacks(np.float64(0.0), 0, force=True)

    def close(self) -> None:
        """Call ``on_close()`` of every callback."""
        if self._compiled is not None:
            for cb in self._compiled.callbacks:
                cb.instance.on_close()

    # ---- PyElastica's stepper protocol: a pyelastica stepper driving this simulator ----
    def _foreign_stepper(self, what: str):
        raise ForeignStepperError(
            f"{type(self).__name__}.{what}: a PyElastica stepper (elastica.PositionVerlet/PEFRL "
            "or elastica.integrate with one) cannot step a softkoop.elastica simulator, whose "
            "time loop runs in C++; take the stepper from softkoop.elastica "
            "(ea.PositionVerlet(), ea.PEFRL(), ea.integrate)"
        )

    def final_systems(self):
        """Not available: PyElastica's Python stepper protocol (see `_foreign_stepper`)."""
        self._foreign_stepper("final_systems")

    def constrain_values(self, time):
        """Not available: PyElastica's Python stepper protocol."""
        self._foreign_stepper("constrain_values")

    def constrain_rates(self, time):
        """Not available: PyElastica's Python stepper protocol."""
        self._foreign_stepper("constrain_rates")

    def synchronize(self, time):
        """Not available: PyElastica's Python stepper protocol."""
        self._foreign_stepper("synchronize")

    def apply_callbacks(self, time, current_step):
        """Not available: PyElastica's Python stepper protocol."""
        self._foreign_stepper("apply_callbacks")

    def _unsupported_method(self, name: str, what: str):
        raise unsupported(
            f"softkoop.elastica: {type(self).__name__}.{name} ({what}) is not supported; see "
            f"the supported list in {DOCS_PAGE}"
        )

    def extend_allowed_types(self, additional_types):
        """Not supported: only softkoop CosseratRod straight rods can be appended."""
        self._unsupported_method("extend_allowed_types", "systems other than CosseratRod")

    def append_allowed_types(self, additional_types):
        """Not supported: only softkoop CosseratRod straight rods can be appended."""
        self._unsupported_method("append_allowed_types", "systems other than CosseratRod")

    def override_allowed_types(self, allowed_types):
        """Not supported: only softkoop CosseratRod straight rods can be appended."""
        self._unsupported_method("override_allowed_types", "systems other than CosseratRod")

    def enable_block_supports(self, *args, **kwargs):
        """Not supported: memory blocks of other system types."""
        self._unsupported_method("enable_block_supports", "memory-block systems")

    def _require_compiled(self):
        if self._compiled is None:
            raise FinalizeError(f"{type(self).__name__}: call finalize() before stepping")
        return self._compiled


class ForeignStepperError(TypeError):
    """A PyElastica stepper was handed a softkoop.elastica simulator (or the reverse)."""


__all__ = [
    "BaseSystemCollection",
    "Constraints",
    "Forcing",
    "Damping",
    "Connections",
    "CallBacks",
    "Contact",
]


def _dampers_run_at_finalize(sim_cls) -> bool:
    """Whether PyElastica 1.0.0's finalize damps the rates once.

    Its Constraints finalisation applies ``constrain_rates`` at t = 0, which runs the dampers
    registered by then. Each mixin registers its finalisation after ``super().__init__()``, so
    they run in reverse MRO order: the dampers exist when Constraints finalizes iff Constraints
    comes before Damping in the MRO (``class Sim(BaseSystemCollection, Constraints, ...,
    Damping)``, the usual order).
    """
    mro = sim_cls.__mro__
    return Constraints in mro and Damping in mro and mro.index(Constraints) < mro.index(Damping)
