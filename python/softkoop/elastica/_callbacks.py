"""Callbacks (PyElastica ``CallBackBaseClass``)."""

from __future__ import annotations

from collections import defaultdict


class CallBackBaseClass:
    """Base class of callbacks.

    Override ``make_callback(system, time, current_step)`` and optionally ``on_close()``.
    Under softkoop.elastica the C++ time loop calls ``make_callback`` only on its sampling
    steps (``current_step % step_skip == 0``); ``step_skip`` is taken from the ``using(...,
    step_skip=...)`` keyword or the instance attribute ``step_skip`` / ``every``. Without one
    the callback is called every step (slow; a SlowPathWarning says so).
    """

    def make_callback(self, system, time, current_step: int) -> None:
        """Record data from ``system`` (a CosseratRod or a container of them)."""

    def on_close(self) -> None:
        """Called once by ``simulator.close()``."""


class MyCallBack(CallBackBaseClass):
    """PyElastica's example callback: stores time, step, position, directors, velocity."""

    def __init__(self, step_skip: int, callback_params: dict):
        self.sample_every = int(step_skip)
        self.step_skip = self.sample_every
        self.callback_params = callback_params

    def make_callback(self, system, time, current_step: int) -> None:
        if current_step % self.sample_every == 0:
            p = self.callback_params
            p["time"].append(time)
            p["step"].append(current_step)
            p["position"].append(system.position_collection.copy())
            p["directors"].append(system.director_collection.copy())
            p["velocity"].append(system.velocity_collection.copy())


def new_callback_store():
    """A defaultdict(list), the usual ``callback_params`` container."""
    return defaultdict(list)


def step_skip_of(callback, kwargs) -> int | None:
    """The sampling interval of a callback instance, or None if it cannot be known."""
    for source in (
        kwargs.get("step_skip"),
        getattr(callback, "step_skip", None),
        getattr(callback, "every", None),
        getattr(callback, "sample_every", None),
    ):
        if source is not None:
            try:
                v = int(source)
            except (TypeError, ValueError):
                continue
            if v >= 1:
                return v
    return None


__all__ = ["CallBackBaseClass", "MyCallBack", "new_callback_store", "step_skip_of"]
