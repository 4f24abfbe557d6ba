"""Boundary-condition descriptors of the Constraints mixin (docs/theory/rod.md §6).

As in PyElastica, `finalize()` passes copies of the initial positions/directors selected by
``constrained_position_idx``/``constrained_director_idx`` positionally to the constructor;
softkoop then compiles the BC into the C++ engine. Custom `ConstraintBase` subclasses are not
supported (NotImplementedError at finalize, naming the class).
"""

from __future__ import annotations

import numpy as np

from ._errors import unsupported


class ConstraintBase:
    """Base class of boundary conditions (PyElastica ``ConstraintBase``)."""

    def __init__(
        self,
        *args,
        _system=None,
        constrained_position_idx=(),
        constrained_director_idx=(),
        **kwargs,
    ):
        self._system = _system
        self.constrained_position_idx = np.array(constrained_position_idx, dtype=int).reshape(-1)
        self.constrained_director_idx = np.array(constrained_director_idx, dtype=int).reshape(-1)

    @property
    def system(self):
        return self._system

    def constrain_values(self, system, time) -> None:
        """Restore constrained positions/directors (overridden by built-ins)."""

    def constrain_rates(self, system, time) -> None:
        """Zero constrained velocities/angular velocities (overridden by built-ins)."""


class FreeBC(ConstraintBase):
    """No constraint."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)


class OneEndFixedBC(ConstraintBase):
    """Clamp node 0 and element 0 to their initial values (PyElastica ``OneEndFixedBC``).

    Like PyElastica it always writes index 0, whatever the indices given; they only select
    which initial data is stored (``fixed_position`` (3,), ``fixed_directors`` (3, 3)).
    """

    def __init__(self, fixed_position, fixed_directors, **kwargs):
        super().__init__(**kwargs)
        self.fixed_position_collection = np.array(fixed_position, dtype=np.float64)
        self.fixed_directors_collection = np.array(fixed_directors, dtype=np.float64)


class FixedConstraint(ConstraintBase):
    """Restore the given nodes' positions and elements' directors; zero their rates."""

    def __init__(self, *args, **kwargs):
        super().__init__(**kwargs)
        n_pos = self.constrained_position_idx.size
        pos = [np.asarray(a, dtype=np.float64) for a in args[:n_pos]]
        dirs = [np.asarray(a, dtype=np.float64) for a in args[n_pos:]]
        self.fixed_positions = np.stack(pos, axis=-1) if pos else np.zeros((3, 0))
        self.fixed_directors = np.stack(dirs, axis=-1) if dirs else np.zeros((3, 3, 0))


class GeneralConstraint(ConstraintBase):
    """Masked translational/rotational constraint (PyElastica ``GeneralConstraint``).

    ``translational_constraint_selector``/``rotational_constraint_selector``: bool (3,), lab
    frame; default all True. Positions are restored on masked components, directors are not.
    """

    def __init__(
        self,
        *fixed_data,
        translational_constraint_selector=None,
        rotational_constraint_selector=None,
        **kwargs,
    ):
        super().__init__(**kwargs)
        t = (
            np.ones(3, dtype=bool)
            if translational_constraint_selector is None
            else np.asarray(translational_constraint_selector)
        )
        r = (
            np.ones(3, dtype=bool)
            if rotational_constraint_selector is None
            else np.asarray(rotational_constraint_selector)
        )
        for name, sel in (
            ("translational_constraint_selector", t),
            ("rotational_constraint_selector", r),
        ):
            if sel.shape != (3,):
                raise ValueError(f"GeneralConstraint: {name} must have shape (3,), got {sel.shape}")
        self.translational_constraint_selector = t.astype(bool)
        self.rotational_constraint_selector = r.astype(bool)
        n_pos = self.constrained_position_idx.size
        pos = [np.asarray(a, dtype=np.float64) for a in fixed_data[:n_pos]]
        self.fixed_positions = np.stack(pos, axis=-1) if pos else np.zeros((3, 0))


class HelicalBucklingBC(ConstraintBase):
    """Not supported by the C++ engine."""

    def __init__(self, *args, **kwargs):
        raise unsupported("softkoop.elastica: HelicalBucklingBC is not supported by the C++ engine")


BUILTIN_CONSTRAINTS = (FreeBC, OneEndFixedBC, FixedConstraint, GeneralConstraint)
