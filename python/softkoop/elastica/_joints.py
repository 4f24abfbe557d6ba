"""Joint descriptors of the Connections mixin (docs/theory/rod.md §7.1, PyElastica 1.0.0)."""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array


def _nonneg(x, owner, name) -> float:
    v = float(x)
    if not np.isfinite(v) or v < 0.0:
        raise ValueError(f"{owner}: {name} must be a finite number >= 0, got {x}")
    return v


class ConnectionBase:
    """Base class of connections between two systems (PyElastica ``ConnectionBase``)."""

    def apply_forces(self, system_one, index_one, system_two, index_two) -> None:
        """Add joint forces (overridden by built-ins)."""

    def apply_torques(self, system_one, index_one, system_two, index_two) -> None:
        """Add joint torques (overridden by built-ins)."""


class FreeJoint(ConnectionBase):
    """F = k·(x2[j] − x1[i]) + nu·(v2[j] − v1[i]); rod 1 += F, rod 2 −= F. k [N/m], nu [N·s/m]."""

    def __init__(self, k, nu):
        self.k = _nonneg(k, type(self).__name__, "k")
        self.nu = _nonneg(nu, type(self).__name__, "nu")


class HingeJoint(FreeJoint):
    """FreeJoint force plus a torque kt [N·m] keeping rod 2's d3 ⟂ ``normal_direction`` (lab)."""

    def __init__(self, k, nu, kt, normal_direction):
        super().__init__(k, nu)
        self.kt = _nonneg(kt, "HingeJoint", "kt")
        n = as_array(normal_direction, "HingeJoint: normal_direction", shape=(3,))
        norm = float(np.linalg.norm(n))
        if norm <= 1e-14:
            raise ValueError("HingeJoint: normal_direction must be a non-zero 3-vector")
        self.normal_direction = n / norm  # PyElastica normalises it


class FixedJoint(FreeJoint):
    """FreeJoint force plus a restoring torque kt, nut toward ``rest_rotation_matrix`` (3, 3)."""

    def __init__(self, k, nu, kt, nut=0.0, rest_rotation_matrix=None):
        super().__init__(k, nu)
        self.kt = _nonneg(kt, "FixedJoint", "kt")
        self.nut = _nonneg(nut, "FixedJoint", "nut")
        R = (
            np.eye(3)
            if rest_rotation_matrix is None
            else as_array(rest_rotation_matrix, "FixedJoint: rest_rotation_matrix", shape=(3, 3))
        )
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-8) or np.linalg.det(R) < 0.0:
            raise ValueError(
                "FixedJoint: rest_rotation_matrix must be a rotation matrix (orthonormal, det +1)"
            )
        self.rest_rotation_matrix = R


def get_relative_rotation_two_systems(system_one, index_one, system_two, index_two):
    """C1·C2ᵀ of element ``index_one`` of system one and ``index_two`` of system two (3, 3).

    The rest rotation to pass to `FixedJoint` so that the current relative orientation is the
    joint's rest state (PyElastica ``get_relative_rotation_two_systems``).
    """
    return (
        system_one.director_collection[..., index_one]
        @ system_two.director_collection[..., index_two].T
    )


BUILTIN_JOINTS = (FreeJoint, HingeJoint, FixedJoint)
