"""Restart files (PyElastica 1.0.0 ``elastica.restart``): the same files, read and written the
same way, so a run saved by softkoop can be continued by PyElastica and the other way round.

A directory holds ``meta.json`` (``{"time": t}``) and one ``CosseratRod_<index>.npz`` per
system, with one entry per rod array (the names of `ARRAY_FIELDS`) plus PyElastica's scalars
``n_nodes``, ``n_elems``, ``ring_rod_flag`` and its (empty: they belong to PyElastica's memory
block) ghost index arrays ``ghost_elems_idx``, ``ghost_voronoi_idx``. PyElastica also writes a
``MemoryBlockCosseratRod_<n>.npz`` of its internal memory block, which its own load_state
skips; softkoop has no memory block, writes none and ignores one it finds.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ._errors import FinalizeError, unsupported
from ._rod import ARRAY_FIELDS, CosseratRod

_GHOSTS = ("ghost_elems_idx", "ghost_voronoi_idx")


def _rod_path(directory: str, idx: int, rod) -> str:
    return os.path.join(directory, f"{type(rod).__name__}_{idx}.npz")


def _rods_only(simulator, what: str) -> list:
    """The simulator's systems, refusing (before any file is touched) a system that is not a
    rod: restart files of surfaces and rigid bodies are not implemented."""
    systems = list(simulator.systems())
    for idx, system in enumerate(systems):
        if not isinstance(system, CosseratRod):
            raise unsupported(
                f"softkoop.elastica: {what} of system {idx} ({type(system).__name__}) is not "
                "supported: restart files hold CosseratRod systems only; save the rods' arrays "
                "and rebuild the other systems in the script (supported list: docs/elastica.md)"
            )
    return systems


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
    rods = _rods_only(simulator, "save_state")
    os.makedirs(directory, exist_ok=True)
    for idx, rod in enumerate(rods):
        data = {"n_nodes": rod.n_nodes, "n_elems": rod.n_elems}
        data.update({name: np.asarray(rod._array(name)) for name in ARRAY_FIELDS})
        data["ring_rod_flag"] = bool(rod.ring_rod_flag)
        data.update({g: np.zeros(0, dtype=np.int32) for g in _GHOSTS})
        np.savez(_rod_path(directory, idx, rod), **data)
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
        A finalized simulator with the same rods (count and sizes) as the saved one.
    directory : str
        Directory holding ``meta.json`` and the ``CosseratRod_<index>.npz`` files.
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
    rods = _rods_only(simulator, "load_state")
    with open(os.path.join(directory, "meta.json")) as f:
        time = json.load(f)["time"]
    for idx, rod in enumerate(rods):
        path = _rod_path(directory, idx, rod)
        with np.load(path, allow_pickle=True) as data:
            for key in data.files:
                _load_entry(rod, key, data[key], path)
    compiled.engine.constrain_after_restart(float(time))
    if verbose:
        print(f"Load complete: {directory}")
        print(f"  Loaded time: {time}")
    return time


def _load_entry(rod, key: str, value: np.ndarray, path: str) -> None:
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
        target = getattr(rod, key)
        if value.shape != target.shape:
            raise ValueError(
                f"load_state: {path}: {key} has shape {value.shape}, the rod's has "
                f"{target.shape}; build the simulator with the saved rod sizes"
            )
        target[...] = value
    else:
        raise ValueError(
            f"load_state: {path} has an entry {key!r} that a softkoop CosseratRod does not "
            "have; the file was not written by save_state for a CosseratRod"
        )
