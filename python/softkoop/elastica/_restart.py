"""Restart files (PyElastica 1.0.0 ``elastica.restart``): the same files, read and written the
same way, so a run saved by softkoop can be continued by PyElastica and the other way round.

A directory holds ``meta.json`` (``{"time": t}``) and one ``<Class>_<index>.npz`` per system
(index in append order), with the entries PyElastica writes for it (its ``__dict__``):

* ``CosseratRod``: one entry per rod array (the names of `ARRAY_FIELDS`) plus the scalars
  ``n_nodes``, ``n_elems``, ``ring_rod_flag`` and the (empty: they belong to PyElastica's memory
  block) ghost index arrays ``ghost_elems_idx``, ``ghost_voronoi_idx``;
* ``Plane``: ``normal`` (3,) and ``origin`` (3, 1);
* ``Cylinder`` / ``Sphere``: ``n_nodes``, ``n_elems``, ``radius``, ``length`` (scalars),
  ``density``, ``volume``, ``mass`` (1,) and the body arrays of `BODY_ARRAYS`.

PyElastica also writes a ``MemoryBlock<Kind>_<n>.npz`` per memory block, which its own
load_state skips; softkoop has no memory block, writes none and ignores one it finds.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ._errors import FinalizeError, unsupported
from ._rigid_bodies import BODY_ARRAYS, RigidBody
from ._rod import ARRAY_FIELDS, CosseratRod
from ._surfaces import Plane

_GHOSTS = ("ghost_elems_idx", "ghost_voronoi_idx")
# A rigid body's constants the engine took at finalize (a file must agree), and those it never
# reads (taken from the file, as PyElastica does).
_BODY_FIXED = ("mass", "radius", "length")
_BODY_FREE_SCALARS = ("density", "volume")
# The arrays a body held by a FixedConstraint takes from a file. The FixedConstraint restores
# its pose and zero velocities right after PyElastica's load_state (constrain_values, then
# constrain_rates), and softkoop keeps a held body's loads and accelerations at zero
# (docs/elastica.md, "Contact"), so the other arrays keep their values.
_HELD_TAKES = ("mass_second_moment_of_inertia", "inv_mass_second_moment_of_inertia")


def _path(directory: str, idx: int, system) -> str:
    return os.path.join(directory, f"{type(system).__name__}_{idx}.npz")


def _restartable(simulator, what: str) -> list:
    """The simulator's systems, refusing (before any file is touched) a system restart files
    cannot hold."""
    systems = list(simulator.systems())
    for idx, system in enumerate(systems):
        if not isinstance(system, (CosseratRod, Plane, RigidBody)):
            raise unsupported(
                f"softkoop.elastica: {what} of system {idx} ({type(system).__name__}) is not "
                "supported: restart files hold CosseratRod, Plane, Cylinder and Sphere systems"
            )
    return systems


def _entries(system) -> dict:
    """The npz entries PyElastica writes for ``system``."""
    if isinstance(system, Plane):
        return {"normal": system.normal, "origin": system.origin}
    if isinstance(system, RigidBody):
        data = {"n_nodes": system.n_nodes, "n_elems": system.n_elems}
        data.update({k: np.float64(getattr(system, k)) for k in ("radius", "length")})
        data.update(
            {
                k: np.reshape(np.float64(getattr(system, k)), 1)
                for k in ("density", "volume", "mass")
            }
        )
        data.update({k: np.asarray(getattr(system, k)) for k in BODY_ARRAYS})
        return data
    data = {"n_nodes": system.n_nodes, "n_elems": system.n_elems}
    data.update({name: np.asarray(system._array(name)) for name in ARRAY_FIELDS})
    data["ring_rod_flag"] = bool(system.ring_rod_flag)
    data.update({g: np.zeros(0, dtype=np.int32) for g in _GHOSTS})
    return data


def save_state(simulator, directory: str = "saved", time=np.float64(0.0), verbose: bool = False):
    """Write every system's arrays and the time [s] to ``directory`` (created if missing).

    Parameters
    ----------
    simulator : BaseSystemCollection
        The simulator (finalized or not).
    directory : str
        Target directory; existing files of the same names are overwritten.
    time : float
        Simulation time [s] stored in ``meta.json``; `load_state` returns it.
    verbose : bool
        Print a confirmation.
    """
    systems = _restartable(simulator, "save_state")
    os.makedirs(directory, exist_ok=True)
    for idx, system in enumerate(systems):
        np.savez(_path(directory, idx, system), **_entries(system))
    with open(os.path.join(directory, "meta.json"), "w") as f:
        json.dump({"time": time}, f)
    if verbose:
        print(f"Save complete: {directory}")
        print(f"  Saved time: {time}")


def load_state(simulator, directory: str = "saved", verbose: bool = False) -> float:
    """Read the files `save_state` (softkoop's or PyElastica's) wrote into a finalized simulator
    built by the same script, then apply the constraints (values, then rates) and every damper
    once at the saved time, as PyElastica's ``load_state`` does.

    Parameters
    ----------
    simulator : BaseSystemCollection
        A finalized simulator with the same systems (kinds, order, rod sizes, planes and
        rigid-body constants) as the saved one.
    directory : str
        Directory holding ``meta.json`` and the ``<Class>_<index>.npz`` files.
    verbose : bool
        Print a confirmation.

    Returns
    -------
    float
        The saved time [s]; continue stepping from it.
    """
    compiled = getattr(simulator, "_compiled", None)
    if compiled is None:
        raise FinalizeError(
            "load_state: simulator is not finalized; call simulator.finalize() before "
            "load_state (PyElastica's order)"
        )
    systems = _restartable(simulator, "load_state")
    with open(os.path.join(directory, "meta.json")) as f:
        time = json.load(f)["time"]
    for idx, system in enumerate(systems):
        path = _path(directory, idx, system)
        load = _loader(system)
        with np.load(path, allow_pickle=True) as data:
            for key in data.files:
                load(system, key, data[key], path)
    compiled.engine.constrain_after_restart(float(time))
    if verbose:
        print(f"Load complete: {directory}")
        print(f"  Loaded time: {time}")
    return time


def _loader(system):
    """The function that loads one npz entry into ``system``."""
    if isinstance(system, Plane):
        return _load_plane_entry
    if isinstance(system, RigidBody):
        return _load_body_entry
    return _load_rod_entry


def _load_rod_entry(rod, key: str, value: np.ndarray, path: str) -> None:
    """One npz entry into ``rod``: arrays copied in place, PyElastica's scalars checked."""
    if key in ("n_nodes", "n_elems"):
        if int(value) != getattr(rod, key):
            raise ValueError(
                f"load_state: {path} holds a rod with {key} = {int(value)}, but the simulator's "
                f"rod has {getattr(rod, key)}; build the simulator with the saved rod sizes"
            )
    elif key == "ring_rod_flag":
        if bool(value) != bool(rod.ring_rod_flag):
            kinds = ("a straight rod", "a ring rod")
            raise ValueError(
                f"load_state: {path} holds {kinds[bool(value)]} but the simulator's rod is "
                f"{kinds[bool(rod.ring_rod_flag)]}; build the simulator with the saved rods"
            )
    elif key in _GHOSTS:
        if value.size:
            raise unsupported(
                f"load_state: {path} has a non-empty {key} (PyElastica memory-block ghosts); "
                "save each rod from a simulator without them"
            )
    elif key in ARRAY_FIELDS:
        _copy_array(rod, key, value, path)[...] = value
    else:
        raise _unknown_entry(rod, key, path)


def _copy_array(system, key: str, value: np.ndarray, path: str) -> np.ndarray:
    """The array ``key`` of ``system``, after checking ``value`` has its shape."""
    target = getattr(system, key)
    if value.shape != target.shape:
        raise ValueError(
            f"load_state: {path}: {key} has shape {value.shape}, the "
            f"{type(system).__name__}'s has {target.shape}; build the simulator with the saved "
            "systems"
        )
    return target


def _unknown_entry(system, key: str, path: str) -> ValueError:
    name = type(system).__name__
    return ValueError(
        f"load_state: {path} has an entry {key!r} that a softkoop {name} does not have; the "
        f"file was not written by save_state for a {name}"
    )


def _load_plane_entry(plane, key: str, value: np.ndarray, path: str) -> None:
    """A plane is compiled into the engine at finalize: the file must hold the same plane."""
    if key not in ("normal", "origin"):
        raise _unknown_entry(plane, key, path)
    if not np.array_equal(_copy_array(plane, key, value, path), value):
        raise ValueError(
            f"load_state: {path}: the plane's {key} {value.ravel()} differs from the "
            f"simulator's {getattr(plane, key).ravel()}; a Plane is static in the engine, so "
            "build the simulator with the saved plane"
        )


def _load_body_entry(body, key: str, value: np.ndarray, path: str) -> None:
    """One npz entry into a Cylinder or Sphere: a free body's arrays are engine views, copied
    in place; a held body takes its inertia only (`_HELD_TAKES`); constants the engine took
    at finalize must agree."""
    if key in ("n_nodes", "n_elems"):
        if int(value) != 1:
            raise ValueError(
                f"load_state: {path}: {key} = {int(value)}, a rigid body has 1; the file was "
                "not written for a Cylinder or Sphere"
            )
    elif key in _BODY_FIXED:
        ours = np.float64(getattr(body, key))
        theirs = np.float64(np.reshape(value, -1)[0])
        # rtol: the libraries compute the constants with different rounding.
        if not np.isclose(theirs, ours, rtol=1e-14, atol=0.0):
            raise ValueError(
                f"load_state: {path}: the {type(body).__name__}'s {key} is {theirs} in the file "
                f"but {ours} in the simulator; the engine took it at finalize, so build the "
                "simulator with the saved body"
            )
    elif key in _BODY_FREE_SCALARS:
        setattr(body, key, np.float64(np.reshape(value, -1)[0]))
    elif key in BODY_ARRAYS:
        target = _copy_array(body, key, value, path)
        # A held body's other arrays are deliberately not taken: its FixedConstraint overwrites
        # the pose and rates after loading, and its loads stay zero (see _HELD_TAKES).
        if body.engine_body is not None or key in _HELD_TAKES:
            target[...] = value
    else:
        raise _unknown_entry(body, key, path)
