"""Free rigid bodies in the engine: which bodies move, their engine indices, and the forcings
PyElastica 1.0.0 applies to them.

A `Cylinder` or `Sphere` that no FixedConstraint holds is added to the engine
(``engine.add_rigid_body``) and stepped with the rods; contacts with it receive its engine body
index, so the reaction moves it. Of the forcings, `GravityForces` (``F += m g``) is native; any
other forcing on a rigid body (or a subclass overriding ``apply_forces``/``apply_torques``)
raises NotImplementedError at finalize.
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
    native = isinstance(f, frc.GravityForces) and not frc.overrides_python(
        f, frc.GravityForces, ("apply_forces", "apply_torques")
    )
    if system_index not in body_index or not native:
        state = "free" if system_index in body_index else "held by a FixedConstraint"
        raise unsupported(
            f"softkoop.elastica: {type(f).__name__} on system {system_index} "
            f"({type(body).__name__}, {state}): the only forcing supported on a rigid body is "
            "GravityForces on a free one; run this script with pyelastica"
        )
    engine.add_rigid_body_gravity(body_index[system_index], f.acc_gravity)


def bind_free_bodies(engine, systems: list, body_index: dict) -> None:
    """From now on the free bodies' arrays are views of the engine state."""
    for i, j in body_index.items():
        systems[i].bind_engine(engine, j)
