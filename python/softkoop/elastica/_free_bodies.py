"""Free rigid bodies in the engine: which bodies move, their engine indices, and the forcings
PyElastica 1.0.0 applies to them.

A `Cylinder` or `Sphere` that no FixedConstraint holds is added to the engine
(``engine.add_rigid_body``) and stepped with the rods; contacts with it receive its engine body
index, so the reaction moves it. The forcings PyElastica's classes apply to a body (one node,
one element) are native: `GravityForces` (``F += m g``), `EndpointForces` and
`EndpointForcesSinusoidal` (start and end force both on the body), `UniformForces` (its
end-node halves cancel the force, as in PyElastica) and `UniformTorques` (``τ += Q τ_lab``).
Any other forcing on a rigid body, a subclass overriding ``apply_forces``/``apply_torques``,
or a forcing on a body held by a FixedConstraint raises NotImplementedError at finalize.
"""

from __future__ import annotations

from . import _forces as frc
from ._errors import unsupported
from ._rigid_bodies import RigidBody


def add_free_bodies(engine, systems: list, fixed: set) -> dict:
    """Add every rigid body not in ``fixed`` (system indices of held bodies) to ``engine``, in
    system order; returns system index -> engine body index."""
    index = {}
    for i, s in enumerate(systems):
        if isinstance(s, RigidBody) and i not in fixed:
            index[i] = s.add_to_engine(engine, f"{type(s).__name__} (system {i})")
    return index


def compile_body_forcing(engine, proxy, system_index: int, body_index: dict, systems) -> None:
    """Add the forcing recorded by ``proxy`` on rigid body ``system_index`` to ``engine``."""
    body = systems[system_index]
    proxy.require_using(f"system {system_index}")
    try:
        f = proxy.cls(*proxy.args, **proxy.kwargs)
    except TypeError as exc:
        raise TypeError(
            f"Unable to construct forcing class {proxy.cls.__name__}: {exc}. "
            "Did you provide all necessary properties?"
        ) from None
    kind = next((k for k in _BODY_FORCINGS if isinstance(f, k)), None)
    native = kind is not None and not frc.overrides_python(
        f, kind, ("apply_forces", "apply_torques")
    )
    if system_index not in body_index or not native:
        state = "free" if system_index in body_index else "held by a FixedConstraint"
        names = ", ".join(k.__name__ for k in _BODY_FORCINGS)
        raise unsupported(
            f"softkoop.elastica: {type(f).__name__} on system {system_index} "
            f"({type(body).__name__}, {state}): the forcings supported on a rigid body are "
            f"{names}, on a free one; run this script with pyelastica"
        )
    _BODY_FORCINGS[kind](engine, body_index[system_index], f)


# The forcings compiled on a free rigid body, each with the engine call that adds it.
_BODY_FORCINGS = {
    frc.GravityForces: lambda e, j, f: e.add_rigid_body_gravity(j, f.acc_gravity),
    frc.EndpointForces: lambda e, j, f: e.add_rigid_body_endpoint_forces(
        j, f.start_force, f.end_force, f.ramp_up_time
    ),
    frc.UniformForces: lambda e, j, f: e.add_rigid_body_uniform_forces(j, f.force),
    frc.UniformTorques: lambda e, j, f: e.add_rigid_body_uniform_torques(j, f.torque),
    frc.EndpointForcesSinusoidal: lambda e, j, f: e.add_rigid_body_endpoint_forces_sinusoidal(
        j, f.start_force_mag, f.end_force_mag, f.ramp_up_time, f.normal_direction, f.roll_direction
    ),
}


def bind_free_bodies(engine, systems: list, body_index: dict) -> None:
    """From now on the free bodies' arrays are views of the engine state."""
    for i, j in body_index.items():
        systems[i].bind_engine(engine, j)
