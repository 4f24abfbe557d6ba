"""PyElastica scripts of the shape of its long-rod examples, for bench_elastica_frontend.py.

Three scripts, written for this benchmark in the style of PyElastica 1.0.0's examples, each
driven either by ``ea.integrate`` or by the script's own Python loop of ``timestepper.step``:

* ``catenary``: n_e = 500, L = 1 m, r = 0.01 m, 0.2 kg, E = 1e4 Pa, both ends held
  (FixedConstraint on nodes 0 and -1, directors 0 and -1), gravity,
  AnalyticalLinearDamper(0.3), dt = 1e-4 s; the callback records time, positions, radius and
  internal forces every 500 steps;
* ``dynamic_cantilever``: n_e = 200, L = 1 m, r = 0.02 m, ρ = 2000 kg/m³, E = 1e6 Pa, clamped
  (OneEndFixedBC), released with the first bending mode's velocity profile, no forcing or
  damping, dt = 1e-4 s; the callback records time, positions and velocities every 100 steps;
* ``timoshenko``: n_e = 100, L = 3 m, r = 0.25 m, ρ = 5000 kg/m³, E = 1e6 Pa, ν = 0.99
  (shear modulus E / (2 (1 + ν))), clamped, EndpointForces (-15, 0, 0) N at the tip ramped up
  over 1 s, AnalyticalLinearDamper(0.1), dt = 0.07 · L / n_e s; the callback records time and
  positions every 500 steps.

Each script returns the recorded positions, (n_samples, 3, n_nodes) [m], so the two engines'
answers can be compared sample by sample. Only the module ``ea`` differs between the runs.
"""

from __future__ import annotations

import contextlib
import io
import time as _time

import numpy as np

EXAMPLES = ("catenary", "dynamic_cantilever", "timoshenko")
LOOPS = ("integrate", "step")

# Elements per example (the size the upstream example runs at).
N_ELEM = {"catenary": 500, "dynamic_cantilever": 200, "timoshenko": 100}


def _recorder(ea, step_skip: int, fields: tuple[str, ...], store: dict):
    """A CallBackBaseClass subclass copying ``fields`` of the rod every ``step_skip`` steps."""

    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip):
            super().__init__()
            self.every = step_skip

        def make_callback(self, system, time, current_step):
            if current_step % self.every == 0:
                store.setdefault("time", []).append(time)
                for name in fields:
                    store.setdefault(name, []).append(getattr(system, name).copy())

    return Record


def _straight_rod(ea, sim, n_elem, direction, normal, length, radius, density, youngs, shear):
    """``ea.CosseratRod.straight_rod`` from the origin along ``direction`` (3,), appended to
    ``sim``; lengths [m], density [kg/m³], moduli [Pa]."""
    rod = ea.CosseratRod.straight_rod(
        n_elem,
        np.zeros(3),
        np.array(direction),
        np.array(normal),
        length,
        radius,
        density,
        youngs_modulus=youngs,
        shear_modulus=shear,
    )
    sim.append(rod)
    return rod


def _clamp(ea, sim, rod):
    """OneEndFixedBC on node 0 and element 0, as the examples clamp a rod."""
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )


def _catenary(ea, sim, n_elem):
    length, radius, mass, youngs = 1.0, 0.01, 0.2, 1e4
    density = mass / (np.pi * radius**2 * length)
    rod = _straight_rod(
        ea, sim, n_elem, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], length, radius, density, youngs,
        youngs / 1.5,
    )  # fmt: skip
    sim.constrain(rod).using(
        ea.FixedConstraint, constrained_position_idx=(0, -1), constrained_director_idx=(0, -1)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    dt = 1e-4
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.3, time_step=dt)
    return rod, dt, 500, ("position_collection", "radius", "internal_forces")


def _dynamic_cantilever(ea, sim, n_elem):
    length, radius = 1.0, 0.02
    rod = _straight_rod(
        ea, sim, n_elem, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], length, radius, 2000.0, 1e6, 1e6 / 1.5
    )
    # First clamped-free bending mode (β L = 1.875104), scaled to a 1 mm/s tip speed.
    s = np.linspace(0.0, length, n_elem + 1)
    b = 1.875104068711961 / length
    shape = np.cosh(b * s) - np.cos(b * s)
    shape -= (
        (np.cosh(b * length) + np.cos(b * length))
        / (np.sinh(b * length) + np.sin(b * length))
        * (np.sinh(b * s) - np.sin(b * s))
    )
    rod.velocity_collection[1, :] = 1e-3 * shape / shape[-1]
    _clamp(ea, sim, rod)
    return rod, 1e-4, 100, ("position_collection", "velocity_collection")


def _timoshenko(ea, sim, n_elem):
    length, radius, youngs, poisson = 3.0, 0.25, 1e6, 0.99
    shear = youngs / (2.0 * (1.0 + poisson))
    rod = _straight_rod(
        ea, sim, n_elem, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], length, radius, 5000.0, youngs, shear
    )
    _clamp(ea, sim, rod)
    sim.add_forcing_to(rod).using(
        ea.EndpointForces,
        np.zeros(3),
        np.array([-15.0, 0.0, 0.0]),
        ramp_up_time=1.0,
    )
    dt = 0.07 * length / n_elem
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.1, time_step=dt)
    return rod, dt, 500, ("position_collection",)


_BUILDERS = {
    "catenary": _catenary,
    "dynamic_cantilever": _dynamic_cantilever,
    "timoshenko": _timoshenko,
}


def run(ea, example: str, loop: str, n_steps: int, engine_only: bool = False):
    """Build ``example`` with module ``ea`` and run ``n_steps`` steps by ``loop``.

    Returns ``(positions, times)``: the recorded positions (n_samples, 3, n_nodes) [m] and a
    dict of wall (``*_s``) and process CPU (``*_cpu_s``) times [s] of the ``setup`` (rod
    construction to finalize) and of the ``loop``. With ``engine_only`` (softkoop only) the
    loop is the bare C++ loop of the compiled system, without callbacks, and positions is
    None."""
    w0, c0 = _time.perf_counter(), _time.process_time()

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks):
        pass

    sim = Sim()
    rod, dt, step_skip, fields = _BUILDERS[example](ea, sim, N_ELEM[example])
    store: dict = {}
    sim.collect_diagnostics(rod).using(_recorder(ea, step_skip, fields, store), step_skip=step_skip)
    sim.finalize()
    stepper = ea.PositionVerlet()
    w1, c1 = _time.perf_counter(), _time.process_time()
    if engine_only:
        sim._compiled.engine.advance(n_steps, dt, False)
    elif loop == "integrate":
        with contextlib.redirect_stdout(io.StringIO()):  # integrate prints the final time
            ea.integrate(stepper, sim, n_steps * dt, n_steps, progress_bar=False)
    else:  # the example's own loop, as scripts with per-step logic write it
        t = 0.0
        for _ in range(n_steps):
            t = stepper.step(sim, t, dt)
    w2, c2 = _time.perf_counter(), _time.process_time()
    times = {
        "setup_s": w1 - w0,
        "setup_cpu_s": c1 - c0,
        "loop_s": w2 - w1,
        "loop_cpu_s": c2 - c1,
    }
    return (None if engine_only else np.asarray(store["position_collection"])), times
