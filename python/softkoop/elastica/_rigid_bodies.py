"""Rigid bodies (PyElastica 1.0.0 ``elastica.rigidbody``): `Cylinder` and `Sphere`.

A body held by ``constrain(body).using(FixedConstraint, constrained_position_idx=(0,),
constrained_director_idx=(0,))`` stays at its initial pose (PyElastica zeroes its velocity at
every stage), so the engine treats it as a static obstacle. A free body is integrated by the
engine's stepper with the rods (cpp/include/softkoop/rod/rigid_body.hpp): at finalize its arrays
are copied into the engine and, from then on, its ``position_collection``, ``velocity_collection``,
``director_collection``, ``omega_collection``, loads and inertia are live views of the engine
state, as PyElastica's memory block makes them views of its own.
"""

from __future__ import annotations

import numpy as np

from ._errors import DOCS_PAGE, UsageValueError, unsupported

# PyElastica rigid-body members the engine runs itself (name -> what it is).
_UNSUPPORTED_MEMBERS = {
    "compute_internal_forces_and_torques": "a stage of PyElastica's Python stepper",
    "update_accelerations": "a stage of PyElastica's Python stepper; the C++ engine runs it",
    "zeroed_out_external_forces_and_torques": (
        "a stage of PyElastica's Python stepper; the C++ engine runs it"
    ),
}

# Arrays of a free body that become engine views at finalize (bound by `bind_engine`).
BODY_ARRAYS = (
    "position_collection",
    "velocity_collection",
    "acceleration_collection",
    "omega_collection",
    "alpha_collection",
    "director_collection",
    "external_forces",
    "external_torques",
    "mass_second_moment_of_inertia",
    "inv_mass_second_moment_of_inertia",
)


class RigidBody:
    """What the rigid bodies share: PyElastica's energy and centre-of-mass methods, one node and
    one element (``n_nodes = n_elems = 1``, as PyElastica's ``RigidBodyBase``)."""

    REQUISITE_MODULES: list = []
    n_nodes = 1
    n_elems = 1
    engine_body = None  # index of this body in the engine once finalized free (bind_engine)

    def add_to_engine(self, engine, name: str) -> int:
        """Copy this free body into ``engine`` (validated there); returns its body index."""
        for attr in ("position_collection", "velocity_collection", "omega_collection"):
            a = np.asarray(getattr(self, attr))
            if a.shape != (3, 1):
                raise UsageValueError(f"{name}: {attr} must have shape (3, 1), got {a.shape}")
        for attr in (
            "director_collection",
            "mass_second_moment_of_inertia",
            "inv_mass_second_moment_of_inertia",
        ):
            a = np.asarray(getattr(self, attr))
            if a.shape != (3, 3, 1):
                raise UsageValueError(f"{name}: {attr} must have shape (3, 3, 1), got {a.shape}")
        return engine.add_rigid_body(
            type(self).__name__,
            self.position_collection[:, 0].copy(),
            self.velocity_collection[:, 0].copy(),
            self.omega_collection[:, 0].copy(),
            np.ascontiguousarray(self.director_collection[:, :, 0]),
            float(self.mass),
            np.ascontiguousarray(self.mass_second_moment_of_inertia[:, :, 0]),
            np.ascontiguousarray(self.inv_mass_second_moment_of_inertia[:, :, 0]),
            float(self.radius),
            float(self.length),
            name,
        )

    def bind_engine(self, engine, body: int) -> None:
        """Replace this body's arrays by views of body ``body`` of ``engine``."""
        for attr in BODY_ARRAYS:
            view = engine.body_view(body, attr)
            view[...] = getattr(self, attr)  # loads added before finalize are kept
            setattr(self, attr, view)
        self.engine_body = body

    def __getattr__(self, name):
        # Only reached when normal lookup fails.
        if name in _UNSUPPORTED_MEMBERS:
            raise unsupported(
                f"softkoop.elastica: {type(self).__name__}.{name} ({_UNSUPPORTED_MEMBERS[name]}) "
                f"is not supported; see the supported list in {DOCS_PAGE}"
            )
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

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


class Cylinder(RigidBody):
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


class Sphere(RigidBody):
    """Rigid sphere (PyElastica ``Sphere``), PyElastica's constructor and arrays.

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
