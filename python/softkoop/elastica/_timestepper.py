"""Steppers and the integration loop (PyElastica 1.0.0 ``elastica.timestepper``).

`integrate` runs the time loop in C++: it advances the engine straight to the next step some
callback samples, calls the Python callbacks there, and continues. Python forcings (slow path)
are called from inside the C++ loop.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from ._errors import DOCS_PAGE, UsageTypeError, UsageValueError, unsupported
from ._system import BaseSystemCollection, ForeignStepperError

_MAX_SEGMENT = 5000
_INF = float("inf")


def _compiled(systems, stepper):
    """The compiled engine of a softkoop simulator; a clear error for anything else (e.g. a
    pyelastica simulator handed to a softkoop stepper). ``stepper``: the stepper whose
    ``step`` was called, None for `integrate`."""
    if not isinstance(systems, BaseSystemCollection):
        owner = "integrate" if stepper is None else f"{type(stepper).__name__}.step"
        raise ForeignStepperError(
            f"softkoop.elastica.{owner}: expected a softkoop.elastica simulator "
            f"(BaseSystemCollection), got {type(systems).__module__}.{type(systems).__name__}; "
            "build the simulator from softkoop.elastica classes, or use pyelastica's stepper "
            "with a pyelastica simulator"
        )
    return systems._require_compiled()


class _SymplecticStepper:
    """Common interface of the symplectic steppers."""

    _pefrl = False
    n_stages = 1
    # step's cache of the last simulator stepped and its compiled engine
    _last_systems = None
    _last_compiled = None

    def __init__(self):
        # PyElastica exposes (prefactor, kinematic, dynamic) tuples; here they only exist so
        # that `extend_stepper_interface` returns something of the same length.
        self.steps_and_prefactors = tuple(range(self.n_stages + 1))

    def step(self, SystemCollection, time, dt) -> np.float64:
        """Advance ``SystemCollection`` by one step of size ``dt`` [s] from ``time`` [s];
        returns the new time. Callbacks sampling the new step (round(time / dt)) are called.

        Scripts call this once per step from their own loop, so the per-call work is kept to
        one C++ crossing: the simulator's compiled engine is looked up once per simulator
        (it cannot change after finalize), and the engine returns the step index with the
        time. The engine may hold PositionVerlet steps back until Python next reads or writes
        the state, then run them together, bit-identically (see `softkoop.elastica._held_steps`);
        a `SimulationDiverged` is then raised by that read and names the step that diverged."""
        if SystemCollection is self._last_systems:
            compiled = self._last_compiled
        else:
            compiled = _compiled(SystemCollection, self)
            self._last_systems, self._last_compiled = SystemCollection, compiled
        # A non-scalar time or dt is reported by name before before_run runs anything (the
        # isinstance test keeps the usual float path cheap).
        for name, value in (("time", time), ("dt", dt)):
            if not isinstance(value, float) and np.ndim(value) != 0:
                raise UsageTypeError(
                    f"{type(self).__name__}.step: {name} must be a scalar number, got an "
                    f"array of shape {np.shape(value)}; pass a float"
                )
        # before_run only where it has work: a Python call, a sizeable share of a short step.
        if compiled.actuated or compiled.watch_constants:
            compiled.before_run()
        try:
            if not 0.0 < dt < _INF:
                raise ValueError(f"{type(self).__name__}.step: dt must be > 0, got {dt}")
            t, current_step, held = compiled.engine.step(
                time, dt, self._pefrl, compiled.watch_radius
            )
        except TypeError:
            raise UsageTypeError(
                f"{type(self).__name__}.step: time and dt must be numbers, got "
                f"time={time!r}, dt={dt!r}"
            ) from None
        if held and not compiled._hidden:
            compiled.hide()
        t = np.float64(t)
        if compiled.callbacks and current_step % compiled.callback_gcd == 0:
            compiled.apply_callbacks(t, current_step)
        return t

    @staticmethod
    def do_step(TimeStepper, steps_and_prefactors, SystemCollection, time, dt) -> np.float64:
        """Legacy ``do_step(stepper, stages, sim, time, dt)`` (same as ``stepper.step``)."""
        return TimeStepper.step(SystemCollection, time, dt)

    def _unsupported(self, name):
        raise unsupported(
            f"softkoop.elastica: {type(self).__name__}.{name} (PyElastica's Python stage "
            f"operators) is not supported: the stages run in C++; see {DOCS_PAGE}"
        )

    def step_methods(self):
        """Not supported (PyElastica's stage operators)."""
        self._unsupported("step_methods")

    def get_steps(self):
        """Not supported (PyElastica's stage operators)."""
        self._unsupported("get_steps")

    def get_prefactors(self):
        """Not supported (PyElastica's stage operators)."""
        self._unsupported("get_prefactors")

    def step_single_instance(self, System, time, dt):
        raise unsupported(
            "softkoop.elastica: stepping a single rod without a simulator is not supported; "
            "append it to a BaseSystemCollection and finalize()"
        )


class PositionVerlet(_SymplecticStepper):
    """Second-order position Verlet (drift–kick–drift), docs/theory/rod.md §5."""

    n_stages = 1


class PEFRL(_SymplecticStepper):
    """Fourth-order position-extended Forest–Ruth-like stepper (4 dynamic stages)."""

    _pefrl = True
    n_stages = 4


def extend_stepper_interface(stepper, system_collection):
    """Legacy interface: returns ``(do_step, stages_and_prefactors)``; use as
    ``time = do_step(stepper, stages, simulator, time, dt)``."""
    if not isinstance(stepper, _SymplecticStepper):
        raise unsupported(f"{stepper} stepper is not supported.")
    return stepper.do_step, stepper.steps_and_prefactors


def integrate(
    stepper,
    systems,
    final_time: float,
    n_steps: int = 1000,
    restart_time: float = 0.0,
    progress_bar: bool = True,
) -> float:
    """Integrate ``systems`` from ``restart_time`` to ``restart_time + final_time`` in
    ``n_steps`` steps (dt = final_time / n_steps), like PyElastica's ``integrate``.

    The loop runs in C++; the Python callbacks are called on their sampling steps only.
    Returns the final time.
    """
    if not isinstance(stepper, _SymplecticStepper):
        raise unsupported(
            f"softkoop.elastica.integrate: stepper {stepper!r} is not "
            "supported (use PositionVerlet or PEFRL)"
        )
    if not final_time > 0.0:
        raise UsageValueError(
            f"integrate: final_time must be > 0 (Final time is negative!), got {final_time}"
        )
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps <= 0:
        raise UsageValueError(f"integrate: n_steps must be a positive integer, got {n_steps!r}")
    compiled = _compiled(systems, None)
    compiled.flush()  # the steps a step loop held back come first
    dt = float(final_time) / n_steps
    compiled.check_dt(dt)
    engine = compiled.engine
    advance = engine.advance
    pefrl = stepper._pefrl
    engine.time = float(restart_time)
    time = np.float64(restart_time)
    skip = compiled.sampling_interval()
    step0 = int(round(float(restart_time) / dt))
    done = 0
    with tqdm(total=int(n_steps), disable=not progress_bar) as bar:
        while done < n_steps:
            chunk = n_steps - done
            if skip:
                chunk = min(chunk, skip - (step0 + done) % skip)
            # Return to Python at least every _MAX_SEGMENT steps: Ctrl-C and the progress bar
            # are serviced there (~10 ms of C++ work).
            chunk = min(chunk, _MAX_SEGMENT)
            compiled.before_run()
            t = advance(chunk, dt, pefrl)
            compiled.after_run()
            done += chunk
            time = np.float64(t)
            if skip and (step0 + done) % skip == 0:
                compiled.apply_callbacks(time, int(round(t / dt)))
            bar.update(chunk)
    print("Final time of simulation is : ", time)
    return float(time)
