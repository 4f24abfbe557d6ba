"""Recording and running helpers shared by the contact tests (tests/elastica/test_contact_*.py):
the same calls work with ``ea`` = pyelastica or softkoop.elastica."""

import numpy as np


def record(ea, sim, system, every, sample):
    """Register a callback on ``system`` (a rod or a list of systems) that appends
    ``sample(system)`` every ``every`` steps; returns the list it fills."""
    store = []

    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip):
            super().__init__()
            self.step_skip = step_skip

        def make_callback(self, system, time, current_step):
            if current_step % self.step_skip == 0:
                store.append(sample(system))

    sim.collect_diagnostics(system).using(Record, step_skip=every)
    return store


def integrate(ea, sim, n_steps, dt, stepper="PositionVerlet"):
    """finalize, then ``n_steps`` steps of ``dt`` [s] with ``stepper`` (PositionVerlet | PEFRL)."""
    sim.finalize()
    ea.integrate(getattr(ea, stepper)(), sim, n_steps * dt, n_steps, progress_bar=False)


def columns(store):
    """The recorded tuples as one array per field."""
    return tuple(np.array([r[k] for r in store]) for k in range(len(store[0])))
