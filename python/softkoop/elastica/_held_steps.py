"""Steps of a script's own ``stepper.step`` loop, held back until Python next looks at the state.

A PyElastica script drives the engine one ``stepper.step`` call at a time. Run one by one, every
step writes the diagnostic arrays (internal forces, strains, ...) a read after it would see, and
two consecutive steps cannot share the drift that ends one and starts the next. So the engine
queues the PositionVerlet steps of such a loop (``Engine.step``) and runs them in one C++ call,
which gives bit for bit the state, diagnostics, time and step of a divergence that the single
steps give, when Python next reads or writes the state:

* any attribute access on a rod of the simulator: while steps are held each rod's class is a
  subclass (`held_class`) whose attribute access first runs them and restores the class, so the
  plain attribute reads of callbacks and slow-path forcings cost nothing extra otherwise;
* any engine method that touches the state (views, time, inputs, constants, restart, advance);
* a callback, which reads the rods it records.

Holding stops as long as Python code keeps a reference to one of the rods' arrays, or a view
of one (the engine compares their reference counts with those at finalize): such code may read
the memory at any time. It is not enabled with a Python forcing (slow path) or free rigid
bodies. A raw address taken from an array (``a.ctypes.data``, ``a.__array_interface__``) holds
no reference the engine can see: memory read through it while steps are held is that of the
last step run. A weak reference to an array stops the holding like a reference.

Steps still held when the simulator is released or the interpreter exits are run then
(`run_at_release`), so a loop that ends without reading the state still meets a divergence; it
cannot be raised there and is reported as a RuntimeWarning.
"""

from __future__ import annotations

import warnings

import numpy as np

from softkoop._core import SimulationDiverged

_HELD_CLASSES: dict[type, type] = {}


def held_class(cls: type) -> type:
    """The subclass of rod class ``cls`` whose attribute access, assignment and deletion first
    run the simulator's held steps (``rod._compiled.flush``, which restores ``cls``)."""
    held = _HELD_CLASSES.get(cls)
    if held is not None:
        return held

    def __getattribute__(self, name):
        object.__getattribute__(self, "_compiled").flush()
        return object.__getattribute__(self, name)

    def __setattr__(self, name, value):
        object.__getattribute__(self, "_compiled").flush()
        setattr(self, name, value)

    def __delattr__(self, name):
        object.__getattribute__(self, "_compiled").flush()
        delattr(self, name)

    held = type(
        cls.__name__,
        (cls,),
        {
            "__slots__": (),
            "__module__": cls.__module__,
            "__qualname__": cls.__qualname__,
            "__doc__": cls.__doc__,
            "__getattribute__": __getattribute__,
            "__setattr__": __setattr__,
            "__delattr__": __delattr__,
        },
    )
    _HELD_CLASSES[cls] = held
    return held


def can_hide(rod) -> bool:
    """True if ``rod``'s class can be swapped for its `held_class` (no slots of its own)."""
    cls = type(rod)
    try:
        object.__setattr__(rod, "__class__", held_class(cls))
    except TypeError:
        return False
    object.__setattr__(rod, "__class__", cls)
    return True


def shared_arrays(rods) -> list:
    """Every array the rods hand to Python code (their attributes, the lazily published ones,
    and the arrays those are views of), each object once."""
    found: dict[int, np.ndarray] = {}
    for rod in rods:
        d = object.__getattribute__(rod, "__dict__")
        arrays = [v for v in d.values() if isinstance(v, np.ndarray)]
        arrays += list(d.get("_constant_views", {}).values())
        for a in arrays:
            while isinstance(a, np.ndarray) and id(a) not in found:
                found[id(a)] = a
                a = a.base
    return list(found.values())


def run_at_release(engine) -> None:
    """Run the steps ``engine`` still holds (the ``weakref.finalize`` of a simulator, called when
    it is released or at interpreter exit): no read follows them, so a divergence in them would
    otherwise go unseen. An exception cannot leave a finalizer, so a `SimulationDiverged` is
    reported as a RuntimeWarning naming its step and time [s]."""
    try:
        engine.flush()
    except SimulationDiverged as exc:
        warnings.warn(
            f"softkoop.elastica: SimulationDiverged at step {exc.step}, time {exc.time} s, in "
            f"steps held back until the simulator was released (nothing read the state after "
            f"them): {exc}",
            RuntimeWarning,
            stacklevel=2,
        )
