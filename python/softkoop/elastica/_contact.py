"""Contact between rods and surfaces (PyElastica 1.0.0 ``elastica.contact_forces`` and the
``Contact`` mixin of ``elastica.modules``).

``simulator.detect_contact_between(rod, plane).using(RodPlaneContact, k=..., nu=...)`` records
the pair in the simulator's FIFO ``synchronize`` list, next to the forcings and joints, as
PyElastica does; `finalize()` compiles the built-in contacts into native C++ interactions
(cpp/include/softkoop/rod/contact_plane.hpp). A user subclass of `NoContact` that overrides
``apply_contact`` runs through the slow path (called from the C++ loop at every stage).
"""

from __future__ import annotations

import copy
import inspect
import warnings

import numpy as np

from ._errors import UsageTypeError, unsupported
from ._forces import SlowPathWarning, overrides_python
from ._rigid_bodies import Cylinder, RigidBody, Sphere
from ._rod import CosseratRod
from ._surfaces import Plane


class NoContact:
    """Base class of contacts (PyElastica ``NoContact``): no force.

    Subclass it and override ``apply_contact(system_one, system_two, time)`` for a contact
    model of your own (slow path), adding to the systems' ``external_forces`` (3, n_nodes)
    [N, lab] and ``external_torques`` (3, n_elems) [N·m, local] in place.
    """

    def __init__(self) -> None:
        pass

    @property
    def _allowed_system_one(self) -> list:
        return [CosseratRod]

    @property
    def _allowed_system_two(self) -> list:
        return [CosseratRod]

    def _check_systems_validity(self, system_one, system_two) -> None:
        for system, allowed in (
            (system_one, self._allowed_system_one),
            (system_two, self._allowed_system_two),
        ):
            if not isinstance(system, tuple(allowed)):
                names = [c.__name__ for c in allowed]
                raise TypeError(
                    f"System provided ({type(system).__name__}) must be derived from {names}."
                )
        if system_one is system_two:
            raise TypeError(
                "First system is identical to second system. Systems must be distinct for contact."
            )

    def apply_contact(self, system_one, system_two, time=np.float64(0.0)) -> None:
        """Add the contact forces between the two systems in place (default: nothing)."""


class _PlaneSpringDamper(NoContact):
    """What the plane contacts share: a spring ``k`` [N/m], a damper ``nu`` [N·s/m] and
    PyElastica's contact tolerance of 1e-4 m; the `Plane` is the second system."""

    def __init__(self, k: float, nu: float) -> None:
        super().__init__()
        self.k = np.float64(k)
        self.nu = np.float64(nu)
        self.surface_tol = np.float64(1.0e-4)

    @property
    def _allowed_system_two(self) -> list:
        return [Plane]


class RodPlaneContact(_PlaneSpringDamper):
    """Rod–plane contact (Gazzola et al. 2018, eq. 4.8): the plane cancels the part of each
    element's total force pushing into it, plus a spring ``k`` [N/m] on the penetration and a
    damper ``nu`` [N·s/m] on the normal velocity; elements farther than 1e-4 m feel nothing.
    The rod is the first system, the `Plane` the second."""


class RodPlaneContactWithAnisotropicFriction(NoContact):
    """`RodPlaneContact` plus Coulomb friction: kinetic and static, with coefficients
    ``[forward, backward, sideways]`` (``static_mu_array``, ``kinetic_mu_array``, (3,)) along
    the in-plane axial direction (forward/backward by the sign of the axial velocity or force)
    and the rolling direction (sideways); ``slip_velocity_tol`` [m/s] sets where the static
    law hands over to the kinetic one. The rod is the first system, the `Plane` the second."""

    def __init__(self, k, nu, slip_velocity_tol, static_mu_array, kinetic_mu_array) -> None:
        super().__init__()
        self.k = np.float64(k)
        self.nu = np.float64(nu)
        self.surface_tol = np.float64(1.0e-4)
        self.slip_velocity_tol = slip_velocity_tol
        (self.static_mu_forward, self.static_mu_backward, self.static_mu_sideways) = static_mu_array
        (self.kinetic_mu_forward, self.kinetic_mu_backward, self.kinetic_mu_sideways) = (
            kinetic_mu_array
        )

    @property
    def _allowed_system_two(self) -> list:
        return [Plane]


class RodRodContact(NoContact):
    """Contact between two distinct rods: a spring ``k`` [N/m] and damper ``nu`` [N·s/m] on the
    overlap of each pair of touching elements (cylinders around the centreline segments), plus
    the part of the pair's force difference that pushes them together."""

    def __init__(self, k, nu) -> None:
        super().__init__()
        self.k = k
        self.nu = nu


class RodSelfContact(NoContact):
    """Self-contact of one rod (``detect_contact_between(rod, rod)``): spring ``k`` [N/m] and
    damper ``nu`` [N·s/m] on the overlap of elements farther apart than about a radius."""

    def __init__(self, k, nu) -> None:
        super().__init__()
        self.k = np.float64(k)
        self.nu = np.float64(nu)

    def _check_systems_validity(self, system_one, system_two) -> None:
        for system in (system_one, system_two):
            if not isinstance(system, CosseratRod):
                raise TypeError(
                    f"System provided ({type(system).__name__}) must be derived from "
                    "['CosseratRod']."
                )
        if system_one is not system_two:
            raise TypeError("First system must be identical to the second system.")


class RodCylinderContact(NoContact):
    """Contact of a rod (first system) with a `Cylinder` (second system; a free one receives
    the reaction force and torque): spring ``k`` [N/m] and damper ``nu`` [N·s/m] on the overlap of each rod
    element with the cylinder, and friction against the slip velocity, the smaller of
    ``velocity_damping_coefficient`` [N·s/m] × slip speed and ``friction_coefficient`` × the
    contact force."""

    def __init__(self, k, nu, velocity_damping_coefficient=0.0, friction_coefficient=0.0):
        super().__init__()
        self.k = np.float64(k)
        self.nu = np.float64(nu)
        self.velocity_damping_coefficient = np.float64(velocity_damping_coefficient)
        self.friction_coefficient = np.float64(friction_coefficient)

    @property
    def _allowed_system_two(self) -> list:
        return [Cylinder]


class RodSphereContact(RodCylinderContact):
    """Contact of a rod (first system) with a `Sphere` (second system; a free one receives the
    reaction force); parameters as `RodCylinderContact`."""

    @property
    def _allowed_system_two(self) -> list:
        return [Sphere]


class CylinderPlaneContact(_PlaneSpringDamper):
    """Contact of a free `Cylinder` (first system) with a `Plane` (second system), Gazzola et
    al. 2018, eq. 4.8 as PyElastica applies it: with d the distance of the centre of mass from
    the plane minus half the length (the orientation is not considered), the plane cancels the
    part of the body's force pushing into it, plus a spring ``k`` [N/m] on the penetration and a
    damper ``nu`` [N·s/m] on the normal velocity; nothing acts while d > 1e-4 m."""

    @property
    def _allowed_system_one(self) -> list:
        return [Cylinder]


# Names of PyElastica 1.0.0 contacts the engine does not run (name -> what it needs).
UNSUPPORTED_CONTACTS: dict = {}

BUILTIN_CONTACTS = (
    RodPlaneContact,
    RodPlaneContactWithAnisotropicFriction,
    RodRodContact,
    RodSelfContact,
    RodSphereContact,
    RodCylinderContact,
    CylinderPlaneContact,
)


class ContactProxy:
    """What ``detect_contact_between(first, second)`` returns; ``using`` records the class."""

    feature = "contact"

    def __init__(self, first_idx: int, second_idx: int):
        self.sys_idx = (first_idx, second_idx)
        self.cls = None
        self.args = ()
        self.kwargs = {}

    def using(self, cls, *args, **kwargs):
        name = getattr(cls, "__name__", "")
        if name in UNSUPPORTED_CONTACTS and not (
            isinstance(cls, type) and issubclass(cls, NoContact)
        ):
            raise unsupported(
                f"softkoop.elastica: {name} ({UNSUPPORTED_CONTACTS[name]}) is not supported by "
                "the C++ engine; run this script with pyelastica"
            )
        if not (isinstance(cls, type) and issubclass(cls, NoContact)):
            raise UsageTypeError(
                f"{cls} is not a valid contact class. Did you forget to derive from NoContact? "
                "(softkoop.elastica.NoContact)"
            )
        self.cls, self.args, self.kwargs = cls, args, kwargs
        return self

    def instantiate(self) -> NoContact:
        if self.cls is None:
            raise RuntimeError(
                "No contacts provided to to establish contact between rod-like object id "
                f"{self.sys_idx[0]} and {self.sys_idx[1]}, but a Contact was intended as per "
                "code. Did you forget to call the `using` method?"
            )
        try:
            inspect.signature(self.cls).bind(*self.args, **self.kwargs)
        except TypeError:
            raise TypeError(
                f"Unable to construct contact class {self.cls.__name__}: check its arguments "
                "(did you provide all necessary contact properties?)"
            ) from None
        return self.cls(*self.args, **self.kwargs)


class Contact:
    """Mixin: ``detect_contact_between(rod, plane).using(RodPlaneContact, k=..., nu=...)``."""

    def detect_contact_between(self, first_system, second_system):
        self._check_open("detect_contact_between")
        proxy = ContactProxy(
            self.get_system_index(first_system), self.get_system_index(second_system)
        )
        self._synchronize.append(("contact", proxy))
        return proxy


def engine_indices(systems: list) -> dict:
    """System index -> engine rod index of every rod (the engine numbers rods 0, 1, ... in the
    order they were appended; surfaces and rigid bodies are not engine rods)."""
    rods = [i for i, s in enumerate(systems) if isinstance(s, CosseratRod)]
    return {i: k for k, i in enumerate(rods)}


def on_engine_rods(proxy, index: dict, n_systems: int):
    """A copy of a forcing/connection/constraint/damper ``proxy`` whose ``sys_idx`` (an index
    or a pair) names engine rods instead of systems."""
    out = copy.copy(proxy)
    idx = proxy.sys_idx
    if isinstance(idx, tuple):
        out.sys_idx = tuple(index[int(i) % n_systems] for i in idx)
    else:
        out.sys_idx = index[int(idx) % n_systems]
    return out


def require_rod_targets(sim, systems: list) -> None:
    """Joints and dampers act on rods only; forcings on rods or rigid bodies (those on a body
    are checked by `_free_bodies.compile_body_forcing`, constraints on one by `fixed_bodies`)."""
    for kind, proxy in [*sim._synchronize, *(("damper", p) for p in sim._damper_list)]:
        if kind == "contact":
            continue
        if kind == "forcing" and isinstance(systems[int(proxy.sys_idx) % len(systems)], RigidBody):
            continue
        for i in np.atleast_1d(proxy.sys_idx):
            i = int(i) % len(systems)
            if not isinstance(systems[i], CosseratRod):
                raise UsageTypeError(
                    f"{type(sim).__name__}: a {kind} was registered on system {i} "
                    f"({type(systems[i]).__name__}), which is not a rod; forcings, "
                    "connections and dampers act on CosseratRod systems only"
                )


def _float(x, owner: str, name: str) -> float:
    v = float(x)
    if not (np.isfinite(v) and v >= 0.0):
        raise ValueError(f"{owner}: {name} must be finite and >= 0, got {x}")
    return v


def fixed_bodies(sim, systems: list) -> set:
    """System indices of the rigid bodies held by a FixedConstraint (every constraint on a
    non-rod system must be one, on index 0); the engine keeps them at their initial pose."""
    from ._constraints import FixedConstraint

    fixed = set()
    for proxy in sim._constraint_list:
        i = int(proxy.sys_idx) % len(systems)
        if isinstance(systems[i], CosseratRod):
            continue
        proxy.require_using(f"system {i}")
        ok = (
            isinstance(systems[i], RigidBody)
            and proxy.cls is FixedConstraint
            and set(proxy.constrained_position_idx) <= {0, -1}
            and len(proxy.constrained_position_idx) == 1
            and set(proxy.constrained_director_idx) <= {0, -1}
            and len(proxy.constrained_director_idx) == 1
        )
        if not ok:
            raise unsupported(
                f"softkoop.elastica: {proxy.cls.__name__} on system {i} "
                f"({type(systems[i]).__name__}): only a Cylinder or Sphere held by FixedConstraint "
                "(constrained_position_idx=(0,), constrained_director_idx=(0,)) is supported"
            )
        fixed.add(i)
    return fixed


def compile_contact(c, proxy, systems: list, bodies: dict, index: dict) -> None:
    """Add the contact recorded by ``proxy`` to the engine ``c.engine`` (or a slow-path hook).
    ``bodies``: system index -> engine body index of the free rigid bodies
    (`_free_bodies.add_free_bodies`; the others are held in place); ``index``: system index ->
    engine rod index (`engine_indices`)."""
    i1, i2 = (int(i) % len(systems) for i in proxy.sys_idx)
    inst = proxy.instantiate()
    one, two = systems[i1], systems[i2]
    inst._check_systems_validity(one, two)
    cls = type(inst)
    name = cls.__name__
    builtin = next((b for b in BUILTIN_CONTACTS if isinstance(inst, b)), None)
    if name in UNSUPPORTED_CONTACTS and builtin is None:
        raise unsupported(
            f"softkoop.elastica: {name} ({UNSUPPORTED_CONTACTS[name]}) is not supported by the "
            "C++ engine; run this script with pyelastica"
        )
    if builtin is None or overrides_python(inst, builtin, ("apply_contact",)):
        if cls.apply_contact is NoContact.apply_contact:
            return  # NoContact itself: no force
        if not isinstance(one, CosseratRod):
            raise unsupported(f"softkoop.elastica: contact {name} needs a rod as its first system")
        label = f"{name} between systems {i1} and {i2}"
        c.hooks.append(label)
        warnings.warn(
            f"softkoop.elastica: {label} is Python code; the C++ time loop calls back into "
            "Python at every stage for it (slow path)",
            SlowPathWarning,
            stacklevel=5,
        )
        apply = inst.apply_contact
        # The engine brings only the first rod's radius up to date before a hook; a second rod's
        # radius must be current too (PyElastica recomputes it in every force evaluation).
        update_radius = c.engine.update_radius if isinstance(two, CosseratRod) else None

        def hook(time):
            if update_radius is not None:
                update_radius()
            apply(system_one=one, system_two=two, time=np.float64(time))

        c.engine.add_hook_forcing(index[i1], hook, name)
        return
    owner = f"{name} between systems {i1} and {i2}"
    k = _float(inst.k, owner, "k")
    nu = _float(inst.nu, owner, "nu")
    if builtin is RodRodContact:
        c.engine.add_rod_rod_contact(index[i1], index[i2], k, nu)
        return
    if builtin is RodSelfContact:
        c.engine.add_rod_self_contact(index[i1], k, nu)
        return
    if builtin is CylinderPlaneContact:
        # On a held cylinder the plane's force is discarded by the constraint: nothing to add.
        if i1 in bodies:
            c.engine.add_cylinder_plane_contact(
                bodies[i1], two.origin.reshape(3), two.normal, k, nu
            )
        return
    if builtin in (RodCylinderContact, RodSphereContact):
        c.engine.add_rod_rigid_body_contact(
            index[i1],
            "Sphere" if builtin is RodSphereContact else "Cylinder",
            two.position_collection[:, 0].copy(),
            np.ascontiguousarray(two.director_collection[:, :, 0]),
            float(two.radius),
            float(two.length),
            k,
            nu,
            _float(inst.velocity_damping_coefficient, owner, "velocity_damping_coefficient"),
            _float(inst.friction_coefficient, owner, "friction_coefficient"),
            bodies.get(i2, -1),
        )
        return
    if builtin is RodPlaneContact:
        c.engine.add_rod_plane_contact(index[i1], two.origin.reshape(3), two.normal, k, nu)
        return
    static_mu = np.array(
        [inst.static_mu_forward, inst.static_mu_backward, inst.static_mu_sideways], dtype=float
    )
    kinetic_mu = np.array(
        [inst.kinetic_mu_forward, inst.kinetic_mu_backward, inst.kinetic_mu_sideways],
        dtype=float,
    )
    c.engine.add_rod_plane_contact_anisotropic(
        index[i1],
        two.origin.reshape(3),
        two.normal,
        k,
        nu,
        float(inst.slip_velocity_tol),
        static_mu,
        kinetic_mu,
    )
