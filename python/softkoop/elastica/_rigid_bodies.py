"""Rigid bodies as far as contact needs them (PyElastica 1.0.0 ``elastica.rigidbody``).

The C++ engine integrates rods only, so a rigid body must not move: a `Cylinder` or `Sphere`
takes part in contact when it is held by ``constrain(cylinder).using(FixedConstraint,
constrained_position_idx=(0,), constrained_director_idx=(0,))``, which in PyElastica keeps it
exactly at its initial pose (its velocity is zeroed at every stage). A free rigid body raises
NotImplementedError at finalize.
"""

from __future__ import annotations

import numpy as np

from ._errors import UsageValueError


class HeldRigidBody:
    """What the rigid bodies share: PyElastica's energy and centre-of-mass methods."""

    REQUISITE_MODULES: list = []

    def compute_position_center_of_mass(self):
        """Centre of mass (3,) [m]."""
        return self.position_collection[..., 0].copy()

    def compute_translational_energy(self):
        """½ m |v|² [J]."""
        v = self.velocity_collection[..., -1]
        return 0.5 * self.mass * np.dot(v, v)

    def compute_rotational_energy(self):
        """½ ωᵀ J ω [J]."""
        jw = np.einsum("ijk,jk->ik", self.mass_second_moment_of_inertia, self.omega_collection)
        return 0.5 * np.einsum("ik,ik->k", self.omega_collection, jw).sum()


class Cylinder(HeldRigidBody):
    """Rigid cylinder (PyElastica ``Cylinder``), PyElastica's constructor and arrays.

    Parameters
    ----------
    start : (3,) array [m]
        Centre of the base; the centre of mass is ``start + direction * base_length / 2``.
    direction : (3,) array
        Unit axis (director d3).
    normal : (3,) array
        Unit vector perpendicular to ``direction`` (director d1).
    base_length, base_radius : float [m], > 0
    density : float [kg/m³], > 0

    Arrays: ``position_collection`` (3, 1), ``director_collection`` (3, 3, 1), velocities,
    ``external_forces``/``external_torques`` (3, 1); ``radius``, ``length``, ``mass``, ...
    """

    def __init__(self, start, direction, normal, base_length, base_radius, density):
        start, direction, normal = (
            np.asarray(a, dtype=np.float64) for a in (start, direction, normal)
        )
        for a, name in ((start, "start"), (direction, "direction"), (normal, "normal")):
            if a.size != 3 or not np.all(np.isfinite(a)):
                raise UsageValueError(
                    f"Cylinder: '{name}' must have 3 finite entries, got shape {a.shape}"
                )
        for v, name in (
            (base_length, "base_length"),
            (base_radius, "base_radius"),
            (density, "density"),
        ):
            if not float(v) > 0.0:
                raise UsageValueError(f"Cylinder: '{name}' ({v}) must be > 0")
        normal = normal.reshape(3)
        tangent = direction.reshape(3)
        binormal = np.cross(tangent, normal)
        self.radius = np.float64(base_radius)
        self.length = np.float64(base_length)
        self.density = np.float64(density)
        self.volume = np.float64(np.pi * base_radius * base_radius * base_length)
        self.mass = np.float64(self.volume * self.density)
        area = np.pi * base_radius * base_radius
        span = area * area / (4.0 * np.pi)
        moa = np.diag(np.array([span, span, 2.0 * span]) * density * base_length)
        self.mass_second_moment_of_inertia = moa.reshape(3, 3, 1)
        self.inv_mass_second_moment_of_inertia = np.linalg.inv(moa).reshape(3, 3, 1)
        self.position_collection = (start + direction * base_length / 2).reshape(3, 1)
        self.velocity_collection = np.zeros((3, 1))
        self.acceleration_collection = np.zeros((3, 1))
        self.omega_collection = np.zeros((3, 1))
        self.alpha_collection = np.zeros((3, 1))
        self.director_collection = np.zeros((3, 3, 1))
        self.director_collection[0, :, 0] = normal
        self.director_collection[1, :, 0] = binormal
        self.director_collection[2, :, 0] = tangent
        self.external_forces = np.zeros((3, 1))
        self.external_torques = np.zeros((3, 1))


class Sphere(HeldRigidBody):
    """Rigid sphere (PyElastica ``Sphere``), PyElastica's constructor and arrays; like a
    `Cylinder`, it takes part in contact when a FixedConstraint holds it.

    Parameters
    ----------
    center : (3,) array [m]
    base_radius : float [m], > 0
    density : float [kg/m³], > 0

    ``length`` is 2·radius and the directors are d1 = x, d2 = y, d3 = z, as in PyElastica.
    """

    def __init__(self, center, base_radius, density):
        center = np.asarray(center, dtype=np.float64)
        if center.size != 3 or not np.all(np.isfinite(center)):
            raise UsageValueError(f"Sphere: center must have 3 finite entries, got {center.shape}")
        for v, name in ((base_radius, "base_radius"), (density, "density")):
            if not float(v) > 0.0:
                raise UsageValueError(f"Sphere: {name} ({v}) must be > 0")
        self.radius = np.float64(base_radius)
        self.density = np.float64(density)
        self.length = np.float64(2 * base_radius)
        self.volume = np.float64(4.0 / 3.0 * np.pi * base_radius**3)
        self.mass = np.float64(self.volume * self.density)
        moa = np.diag(np.full(3, 2.0 / 5.0 * self.mass * self.radius**2))
        self.mass_second_moment_of_inertia = moa.reshape(3, 3, 1)
        self.inv_mass_second_moment_of_inertia = np.linalg.inv(moa).reshape(3, 3, 1)
        self.position_collection = center.reshape(3, 1).copy()
        for name in ("velocity", "acceleration", "omega", "alpha"):
            setattr(self, f"{name}_collection", np.zeros((3, 1)))
        self.director_collection = np.eye(3).reshape(3, 3, 1).copy()
        self.external_forces = np.zeros((3, 1))
        self.external_torques = np.zeros((3, 1))
