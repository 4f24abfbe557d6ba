"""Steps a script's own `stepper.step` loop holds back (softkoop.elastica._held_steps).

The engine may queue PositionVerlet steps until Python next reads or writes the state. Every
way of looking at the state must see exactly (``==``) what the steps run one at a time give:
the reference simulators here are built with holding switched off, which is the path every step
took before holding existed.
"""

from __future__ import annotations

import contextlib
import gc
import io
import os
import re
import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest

import softkoop
import softkoop.elastica as sk
from helpers.elastica_scripts import rl_action_changes, sagging_rod
from softkoop.elastica._compile import CompiledSimulator
from softkoop.elastica._rod_arrays import ARRAY_FIELDS

DT = 1e-4


@pytest.fixture
def pair(monkeypatch):
    """build(**kw) -> (held (sim, rod), reference (sim, rod)): helpers' sagging_rod twice, its
    callback's records in ``sim.store``, the reference with holding off."""

    def build(**kw):
        pair = []
        for holding in (True, False):
            store = []
            with monkeypatch.context() as m:
                if not holding:
                    m.setattr(CompiledSimulator, "allow_held_steps", lambda self: None)
                sim, rod = sagging_rod(sk, store, **kw)
            sim.store = store
            pair.append((sim, rod))
        return pair

    return build


def assert_same_state(rod, ref):
    for name in ARRAY_FIELDS:
        a, b = getattr(rod, name), getattr(ref, name)
        assert np.array_equal(a, b), name


def run(stepper, sim, t, n, dt=DT):
    for _ in range(n):
        t = stepper.step(sim, t, dt)
    return t


@pytest.mark.parametrize("record_every", [7, None])
def test_every_array_read_after_held_steps_equals_single_steps(pair, record_every):
    (sim, rod), (ref_sim, ref) = pair(step_skip=record_every)
    stepper, ref_stepper = sk.PositionVerlet(), sk.PositionVerlet()
    t = t_ref = 0.0
    for n in (1, 2, 3, 10, 57, 300):
        t = run(stepper, sim, t, n)
        t_ref = run(ref_stepper, ref_sim, t_ref, n)
        assert ref_sim._compiled.engine.held_steps == 0
        if n > 1 and record_every is None:
            assert sim._compiled.engine.held_steps > 0  # the read below runs them
        assert t == t_ref
        assert_same_state(rod, ref)
        assert sim._compiled.engine.step_count == ref_sim._compiled.engine.step_count
    assert type(rod) is sk.CosseratRod  # shown again after the read


def test_reading_after_every_step_backs_off_from_holding(pair):
    (sim, rod), (ref_sim, ref) = pair(step_skip=None)
    engine = sim._compiled.engine
    stepper, ref_stepper = sk.PositionVerlet(), sk.PositionVerlet()
    t = t_ref = 0.0
    held = 0
    for _ in range(300):
        t = stepper.step(sim, t, DT)
        t_ref = ref_stepper.step(ref_sim, t_ref, DT)
        held += engine.held_steps
        assert np.array_equal(rod.position_collection, ref.position_collection)
    assert held < 12  # 1, 2, 4, ... 64 steps at once after each lone held step
    t = run(stepper, sim, t, 100)  # not read in between: held again (after <= 64 at once)
    assert engine.held_steps > 0


def test_callback_samples_equal_single_steps(pair):
    (sim, rod), (ref_sim, ref) = pair(step_skip=5)
    run(sk.PositionVerlet(), sim, 0.0, 203)
    run(sk.PositionVerlet(), ref_sim, 0.0, 203)
    got, want = sim.store, ref_sim.store
    assert len(got) == len(want) == 41
    for a, b in zip(got, want):
        assert a[0] == b[0] and a[1] == b[1]
        for x, y in zip(a[2:], b[2:]):
            assert np.array_equal(x, y)


def test_a_kept_view_stops_holding_and_sees_the_live_state(pair):
    (sim, rod), (ref_sim, ref) = pair(step_skip=None)  # a callback's reads run the steps too
    engine = sim._compiled.engine
    stepper = sk.PositionVerlet()
    t = run(stepper, sim, 0.0, 5)
    assert engine.held_steps == 5
    keeps = (
        lambda: rod.position_collection[2],  # a slice: a view of the view
        lambda: memoryview(rod.omega_collection),
        lambda: rod.director_collection,
        lambda: rod.mass,  # published on first access
        lambda: weakref.ref(rod.velocity_collection),  # the engine's own reference object
        lambda: weakref.ref(rod.tangents, lambda _: None),  # a second weak reference
    )
    for keep_one in keeps:
        keep = keep_one()
        t = run(stepper, sim, t, 3)
        assert engine.held_steps == 0
        del keep
    t = run(stepper, sim, t, 4)
    assert engine.held_steps == 4  # nothing kept any more
    sag = rod.velocity_collection[2]
    t = run(stepper, sim, t, 1)
    assert engine.held_steps == 0
    t_ref = run(sk.PositionVerlet(), ref_sim, 0.0, 5 + 3 * len(keeps) + 4 + 1)
    assert np.array_equal(sag, ref.velocity_collection[2])  # read through the kept slice
    assert t == t_ref
    assert_same_state(rod, ref)


def test_writes_between_steps_act_as_on_single_steps(pair):
    (sim, rod), (ref_sim, ref) = pair(step_skip=None)
    stepper, ref_stepper = sk.PositionVerlet(), sk.PositionVerlet()
    t = run(stepper, sim, 0.0, 20)
    t_ref = run(ref_stepper, ref_sim, 0.0, 20)
    for r in (rod, ref):
        r.velocity_collection[2, 5] += 1e-3
        r.mass[3] *= 1.5  # a constant array: the engine's caches follow it
    t = run(stepper, sim, t, 30)
    t_ref = run(ref_stepper, ref_sim, t_ref, 30)
    assert sim._compiled.engine.held_steps == 30
    for r in (rod, ref):
        r.omega_collection = r.omega_collection * 0.5  # whole-array assignment
    t = run(stepper, sim, t, 30)
    t_ref = run(ref_stepper, ref_sim, t_ref, 30)
    assert t == t_ref
    assert_same_state(rod, ref)


def test_a_script_keeping_its_own_time_gets_the_same_steps(pair):
    (sim, rod), (ref_sim, ref) = pair()
    stepper, ref_stepper = sk.PositionVerlet(), sk.PositionVerlet()
    t = 0.0
    for _ in range(40):
        stepper.step(sim, t, DT)
        ref_stepper.step(ref_sim, t, DT)
        t += DT  # differs from the stepper's time in the last bits: each step restarts the queue
    assert_same_state(rod, ref)


def test_integrate_save_state_and_methods_after_held_steps(pair, tmp_path):
    (sim, rod), (ref_sim, ref) = pair()
    run(sk.PositionVerlet(), sim, 0.0, 25)
    run(sk.PositionVerlet(), ref_sim, 0.0, 25)
    for name in (
        "compute_position_center_of_mass",
        "compute_velocity_center_of_mass",
        "compute_bending_energy",
    ):
        run(sk.PositionVerlet(), sim, 0.0, 0)
        assert np.array_equal(getattr(rod, name)(), getattr(ref, name)())
    run(sk.PositionVerlet(), sim, 25 * DT, 3)
    run(sk.PositionVerlet(), ref_sim, 25 * DT, 3)
    sk.save_state(sim, str(tmp_path / "held"), time=0.0)
    sk.save_state(ref_sim, str(tmp_path / "ref"), time=0.0)
    a, b = (np.load(tmp_path / d / "CosseratRod_0.npz") for d in ("held", "ref"))
    for key in b.files:
        assert np.array_equal(a[key], b[key]), key
    run(sk.PositionVerlet(), sim, 0.0, 11)
    run(sk.PositionVerlet(), ref_sim, 0.0, 11)
    with contextlib.redirect_stdout(io.StringIO()):
        sk.integrate(sk.PositionVerlet(), sim, 50 * DT, 50, progress_bar=False)
        sk.integrate(sk.PositionVerlet(), ref_sim, 50 * DT, 50, progress_bar=False)
    assert_same_state(rod, ref)


def test_divergence_names_the_same_step(pair):
    dt = 1e-4
    push = (sk.UniformForces, 1e157, np.array([0.0, 0.0, 1.0]))  # overflows in a few 100 steps
    (sim, rod), (ref_sim, ref) = pair(dt=dt, forcing=push)
    with pytest.raises(softkoop.SimulationDiverged) as want:
        run(sk.PositionVerlet(), ref_sim, 0.0, 5000, dt)
    t = 0.0
    with pytest.raises(softkoop.SimulationDiverged) as got:
        for _ in range(5000):
            t = sk.PositionVerlet().step(sim, t, dt)
        rod.position_collection  # noqa: B018 - the read runs the held steps
    assert got.value.step == want.value.step
    assert got.value.time == want.value.time
    assert 10 < want.value.step < 1000  # within the first queue


PUSH = (sk.UniformForces, 1e157, np.array([0.0, 0.0, 1.0]))  # overflows in a few 100 steps


def test_divergence_in_steps_held_at_release_warns():
    sim, rod = sagging_rod(sk, [], step_skip=None, forcing=PUSH)
    engine, stepper = sim._compiled.engine, sk.PositionVerlet()
    run(stepper, sim, 0.0, 1000)  # ends without reading the state
    assert engine.held_steps > 10
    with pytest.warns(RuntimeWarning, match=r"SimulationDiverged at step \d+, time .* released"):
        del sim, rod, stepper
        gc.collect()
    assert engine.held_steps == 0


def test_divergence_in_steps_held_at_exit_is_shown(tmp_path):
    script = tmp_path / "loop.py"
    script.write_text(
        "import numpy as np\n"
        "import softkoop.elastica as sk\n"
        "from helpers.elastica_scripts import sagging_rod\n"
        "push = (sk.UniformForces, 1e157, np.array([0.0, 0.0, 1.0]))\n"
        "sim, rod = sagging_rod(sk, [], step_skip=None, forcing=push)\n"
        "stepper, t = sk.PositionVerlet(), 0.0\n"
        "for _ in range(1000):\n"
        "    t = stepper.step(sim, t, 1e-4)\n"
        "assert sim._compiled.engine.held_steps > 10\n"
    )
    # The package this process imported (the in-place build in development, else the install),
    # and the tests' helpers.
    import softkoop

    tests = Path(__file__).resolve().parents[1]
    package = Path(softkoop.__file__).resolve().parents[1]
    path = os.pathsep.join([str(package), str(tests), os.environ.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, str(script)],
        env={**os.environ, "PYTHONPATH": path},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert re.search(
        r"RuntimeWarning: softkoop.elastica: SimulationDiverged at step \d+", out.stderr
    )


def test_no_holding_with_pefrl_or_a_python_forcing():
    sim, rod = sagging_rod(sk, [])
    run(sk.PEFRL(), sim, 0.0, 3)
    assert sim._compiled.engine.held_steps == 0

    class Push(sk.NoForces):
        def apply_forces(self, system, time=0.0):
            system.external_forces[2, -1] += 1e-3

    with pytest.warns(sk.SlowPathWarning):
        sim, rod = sagging_rod(sk, [], forcing=(Push,))
    run(sk.PositionVerlet(), sim, 0.0, 3)
    assert sim._compiled.engine.held_steps == 0


def test_activations_edited_between_steps_equal_single_steps(monkeypatch):
    # Elastica-RL: the spline muscles' activation list is edited in place between runs of steps.
    hidden = []
    hide = CompiledSimulator.hide
    with monkeypatch.context() as m:
        m.setattr(CompiledSimulator, "hide", lambda self: hidden.append(1) or hide(self))
        held = rl_action_changes(sk)
    assert len(hidden) >= 9  # steps were held between the callbacks (every 100 steps)
    with monkeypatch.context() as m:
        m.setattr(CompiledSimulator, "allow_held_steps", lambda self: None)
        ref = rl_action_changes(sk)
    assert held.keys() == ref.keys()
    for key in ref:
        assert np.array_equal(held[key], ref[key]), key
