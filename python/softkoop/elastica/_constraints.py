"""Boundary-condition descriptors of the Constraints mixin (docs/theory/rod.md §6).

As in PyElastica, `finalize()` passes copies of the initial positions/directors selected by
``constrained_position_idx``/``constrained_director_idx`` positionally to the constructor;
softkoop then compiles the BC into the C++ engine. Custom `ConstraintBase` subclasses are not
supported (NotImplementedError at finalize, naming the class).
"""

from __future__ import annotations

import numpy as np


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
    """Twist-and-slack ends of the helical buckling case (PyElastica ``HelicalBucklingBC``;
    Gazzola et al., R. Soc. Open Sci. 2018).

    Until ``twisting_time`` [s] (> 0) the first and last nodes move towards each other along
    the end-to-end axis e at ``slack``/(2·twisting_time) [m/s] each, and the first and last
    elements spin at ±π·``number_of_rotations``/twisting_time [rad/s] about e (written into
    ω as given, as PyElastica does); afterwards both ends are held at the positions moved by
    ``slack``/2 [m] and the directors rotated by ±π·number_of_rotations. Positional data, as
    finalize passes it: first/last node positions (3,) and first/last element directors (3, 3)
    (constrained_position_idx=(0, -1), constrained_director_idx=(0, -1)).
    """

    def __init__(
        self,
        position_start,
        position_end,
        director_start,
        director_end,
        twisting_time,
        slack,
        number_of_rotations,
        **kwargs,
    ):
        super().__init__(**kwargs)
        owner = "HelicalBucklingBC"
        self.twisting_time = np.float64(twisting_time)
        if not (np.isfinite(self.twisting_time) and self.twisting_time > 0.0):
            raise ValueError(f"{owner}: twisting_time must be > 0, got {twisting_time}")
        position_start = np.asarray(position_start, dtype=np.float64)
        position_end = np.asarray(position_end, dtype=np.float64)
        axis = position_end - position_start
        norm = np.linalg.norm(axis)
        if not norm > 0.0:
            raise ValueError(
                f"{owner}: the first and last node coincide; the twist axis needs distinct ends"
            )
        angle_vel_scalar = np.float64(
            (2.0 * number_of_rotations * np.pi / self.twisting_time) / 2.0
        )
        shrink_vel_scalar = np.float64(slack / (self.twisting_time * 2.0))
        direction = axis / norm
        self.final_start_position = position_start + slack / 2.0 * direction
        self.final_end_position = position_end - slack / 2.0 * direction
        self.ang_vel = angle_vel_scalar * direction
        self.shrink_vel = shrink_vel_scalar * direction
        theta = np.float64(number_of_rotations * np.pi)
        self.final_start_directors = _rotation_matrix(theta, direction) @ np.asarray(
            director_start, dtype=np.float64
        )
        self.final_end_directors = _rotation_matrix(-theta, direction) @ np.asarray(
            director_end, dtype=np.float64
        )


def _rotation_matrix(scale: float, axis: np.ndarray) -> np.ndarray:
    """Rodrigues rotation by ``scale``·|axis| [rad] about ``axis`` (3,), in PyElastica's
    director convention and float order (its ``_get_rotation_matrix`` for one axis)."""
    v0, v1, v2 = (float(a) for a in axis)
    theta = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    v0, v1, v2 = v0 / (theta + 1e-14), v1 / (theta + 1e-14), v2 / (theta + 1e-14)
    theta *= scale
    s, c = np.sin(theta), 1.0 - np.cos(theta)
    return np.array(
        [
            [1.0 - c * (v1 * v1 + v2 * v2), s * v2 + c * v0 * v1, -s * v1 + c * v0 * v2],
            [-s * v2 + c * v0 * v1, 1.0 - c * (v0 * v0 + v2 * v2), s * v0 + c * v1 * v2],
            [s * v1 + c * v0 * v2, -s * v0 + c * v1 * v2, 1.0 - c * (v0 * v0 + v1 * v1)],
        ]
    )


BUILTIN_CONSTRAINTS = (FreeBC, OneEndFixedBC, FixedConstraint, GeneralConstraint, HelicalBucklingBC)
