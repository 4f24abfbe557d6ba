"""softkoop.elastica API surface: rod arrays vs pyelastica's constructor, live views, callback
sampling, the slow path, bad input and the NotImplementedError surface."""

import warnings

import numpy as np
import pytest

import softkoop
import softkoop.elastica as ea
from helpers.elastica_scripts import simulator_class

elastica = pytest.importorskip("elastica")

START, DIR, NORMAL = np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])


def arm(n=10, module=ea, radius=0.05, density=1000.0, **kw):
    return module.CosseratRod.straight_rod(
        n, START.copy(), DIR.copy(), NORMAL.copy(), 1.0, radius, density, youngs_modulus=1e7, **kw
    )


Sim = simulator_class(
    ea, "Constraints", "Forcing", "Damping", "Connections", "CallBacks", "Contact"
)


FIELDS = [
    "position_collection",
    "director_collection",
    "radius",
    "density",
    "volume",
    "mass",
    "mass_second_moment_of_inertia",
    "inv_mass_second_moment_of_inertia",
    "shear_matrix",
    "bend_matrix",
    "rest_lengths",
    "rest_voronoi_lengths",
    "lengths",
    "tangents",
    "dilatation",
    "voronoi_dilatation",
    "sigma",
    "kappa",
    "rest_sigma",
    "rest_kappa",
]


@pytest.mark.parametrize(
    "radius,density,kw",
    [
        (0.05, 1000.0, {}),
        (np.linspace(0.05, 0.02, 10), np.linspace(900.0, 1200.0, 10), {"shear_modulus": 4e6}),
    ],
)
def test_straight_rod_arrays_match_pyelastica(radius, density, kw):
    ours = arm(10, ea, radius, density, **kw)
    ref = arm(10, elastica, radius, density, **kw)
    for name in FIELDS:
        a, b = getattr(ours, name), getattr(ref, name)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15, err_msg=name)


def test_pre_curved_rod_kappa_matches_pyelastica():
    n, R = 10, 0.5
    theta = np.linspace(0.0, np.pi / 2, n + 1)
    pos = np.stack([R * (1 - np.cos(theta)), np.zeros(n + 1), R * np.sin(theta)])
    t = np.diff(pos, axis=1)
    t /= np.linalg.norm(t, axis=0)
    d1 = np.tile(np.array([0.0, 1.0, 0.0])[:, None], (1, n))
    d2 = np.cross(t, d1, axisa=0, axisb=0, axisc=0)
    directors = np.stack([d1, d2, t])
    kw = dict(position=pos, directors=directors)
    ours = ea.CosseratRod.straight_rod(
        n, START, DIR, np.array([0.0, 1.0, 0.0]), 1.0, 0.01, 1000.0, youngs_modulus=1e6, **kw
    )
    ref = elastica.CosseratRod.straight_rod(
        n, START, DIR, np.array([0.0, 1.0, 0.0]), 1.0, 0.01, 1000.0, youngs_modulus=1e6, **kw
    )
    assert np.max(np.abs(ref.kappa)) > 1.0
    np.testing.assert_allclose(ours.kappa, ref.kappa, rtol=1e-12, atol=1e-12)


def test_attributes_are_live_views_of_the_engine():
    sim = Sim()
    rod = arm()
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([9.81, 0.0, 0.0]))
    sim.finalize()
    x = rod.position_collection
    assert x.shape == (3, 11) and rod.director_collection.shape == (3, 3, 10)
    assert rod.omega_collection.shape == (3, 10) and rod.mass.shape == (11,)
    before = x.copy()
    ea.integrate(ea.PositionVerlet(), sim, 0.01, 100, progress_bar=False)
    assert x is rod.position_collection or np.shares_memory(x, rod.position_collection)
    assert np.max(np.abs(x - before)) > 1e-6  # the same array object saw the C++ update
    np.testing.assert_array_equal(x[:, 0], before[:, 0])  # clamp held
    # writes go to the engine: displace the tip velocity and step once
    rod.velocity_collection[1, -1] = 1.0
    t = ea.PositionVerlet().step(sim, 0.01, 1e-4)
    assert rod.position_collection[1, -1] > 5e-5 and abs(t - 0.0101) < 1e-15


def test_initial_velocity_set_before_finalize_is_used():
    sim = Sim()
    rod = arm()
    rod.velocity_collection[0, :] = 0.1
    sim.append(rod)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, 0.01, 100, progress_bar=False)
    np.testing.assert_allclose(rod.position_collection[0], 0.001, rtol=1e-9)


class Counter(ea.CallBackBaseClass):
    def __init__(self, step_skip=None, log=None):
        if step_skip is not None:
            self.step_skip = step_skip
        self.log = log

    def make_callback(self, system, time, current_step):
        self.log.append(current_step)

    def on_close(self):
        self.log.append("closed")


def test_callbacks_run_only_on_sampling_steps_and_close():
    sim = Sim()
    rod = arm()
    sim.append(rod)
    a, b = [], []
    sim.collect_diagnostics(rod).using(Counter, step_skip=100, log=a)
    sim.collect_diagnostics([rod]).using(Counter, step_skip=150, log=b)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, 0.1, 1000, progress_bar=False)
    sim.close()
    assert a == list(range(0, 1001, 100)) + ["closed"]
    assert b == list(range(0, 1001, 150)) + ["closed"]


def test_callback_without_step_skip_warns_and_runs_every_step():
    sim = Sim()
    rod = arm()
    sim.append(rod)
    log = []
    sim.collect_diagnostics(rod).using(Counter, log=log)
    with pytest.warns(ea.SlowPathWarning, match="step_skip"):
        sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, 0.001, 10, progress_bar=False)
    assert log == list(range(11))


def test_python_forcing_warns_and_is_applied():
    class Push(ea.NoForces):
        def apply_forces(self, system, time=0.0):
            system.external_forces[0, :] += 1.0

    sim = Sim()
    rod = arm()
    sim.append(rod)
    sim.add_forcing_to(rod).using(Push)
    with pytest.warns(ea.SlowPathWarning, match="Push on rod 0"):
        sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, 0.01, 100, progress_bar=False)
    assert np.all(rod.velocity_collection[0] > 0.0)


def test_python_forcing_exception_propagates():
    class Broken(ea.NoForces):
        def apply_forces(self, system, time=0.0):
            raise KeyError("user bug")

    sim = Sim()
    rod = arm()
    sim.append(rod)
    sim.add_forcing_to(rod).using(Broken)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim.finalize()
    with pytest.raises(KeyError, match="user bug"):
        ea.integrate(ea.PositionVerlet(), sim, 0.001, 10, progress_bar=False)


def test_divergence_raises_simulation_diverged_naming_rod():
    sim = Sim()
    rod = arm(10)
    sim.append(rod)
    # an absurd tip force overflows the state to inf within a few steps
    sim.add_forcing_to(rod).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([1e305, 0.0, 0.0]),
        ramp_up_time=1e-4,
    )
    sim.finalize()
    with pytest.raises(softkoop.SimulationDiverged, match="rod 0") as info:
        ea.integrate(ea.PositionVerlet(), sim, 0.1, 1000, progress_bar=False)
    assert "step" in str(info.value)


# ---- bad input: the same errors as PyElastica, plus the engine's checks ----


def test_nu_and_poisson_ratio_raise_like_pyelastica():
    for module in (ea, elastica):
        with pytest.raises(ValueError, match="nu"):
            module.CosseratRod.straight_rod(
                10, START, DIR, NORMAL, 1.0, 0.05, 1000.0, nu=10.0, youngs_modulus=1e7
            )
        with pytest.raises(NameError, match="shear_modulus"):
            module.CosseratRod.straight_rod(
                10, START, DIR, NORMAL, 1.0, 0.05, 1000.0, youngs_modulus=1e7, poisson_ratio=0.5
            )


@pytest.mark.parametrize(
    "args,kw,match",
    [
        ((1, START, DIR, NORMAL, 1.0, 0.05, 1000.0), {}, "n_elements"),
        ((10, START, DIR, DIR, 1.0, 0.05, 1000.0), {}, "perpendicular"),
        ((10, START, np.zeros(3), NORMAL, 1.0, 0.05, 1000.0), {}, "direction"),
        ((10, START, DIR, NORMAL, 1.0, -0.05, 1000.0), {}, "base_radius"),
        ((10, START, DIR, NORMAL, 1.0, np.ones(3), 1000.0), {}, "base_radius"),
        ((10, START, DIR, NORMAL, 1.0, 0.05, 0.0), {}, "density"),
        ((10, START, DIR, NORMAL, 0.0, 0.05, 1000.0), {}, "base_length"),
        (
            (10, START, DIR, NORMAL, 1.0, 0.05, 1000.0),
            {"rest_kappa": np.zeros((3, 10))},
            "rest_kappa",
        ),
    ],
)
def test_straight_rod_bad_input(args, kw, match):
    with pytest.raises(ValueError, match=match):
        ea.CosseratRod.straight_rod(*args, youngs_modulus=1e7, **kw)


def test_youngs_modulus_is_keyword_only():
    with pytest.raises(TypeError):
        ea.CosseratRod.straight_rod(10, START, DIR, NORMAL, 1.0, 0.05, 1000.0, 1e7)


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"damping_constant": 1.0, "uniform_damping_constant": 1.0},
        {"translational_damping_constant": 1.0},
    ],
)
def test_damper_protocol_errors_like_pyelastica(kw):
    for module, S in ((ea, Sim), (elastica, None)):
        if module is elastica:

            class S(elastica.BaseSystemCollection, elastica.Damping):
                pass

        sim = S()
        rod = arm(module=module)
        sim.append(rod)
        sim.dampen(rod).using(module.AnalyticalLinearDamper, time_step=1e-4, **kw)
        with pytest.raises(ValueError, match="AnalyticalLinearDamper"):
            sim.finalize()


def test_using_a_non_forcing_class_raises():
    sim = Sim()
    rod = arm()
    sim.append(rod)
    with pytest.raises((TypeError, AssertionError), match="NoForces"):
        sim.add_forcing_to(rod).using(ea.FreeJoint, k=1.0, nu=0.0)


def test_unknown_rod_and_bad_connect_index():
    sim = Sim()
    r1, r2 = arm(), arm()
    sim.append(r1)
    with pytest.raises(ValueError, match="append"):
        sim.constrain(r2)
    sim.append(r2)
    with pytest.raises(ValueError, match="exceeds"):
        sim.connect(r1, r2, first_connect_idx=50, second_connect_idx=0)
    with pytest.raises(TypeError, match="different"):
        sim.connect(r1, r2, first_connect_idx=-1, second_connect_idx=(0,))
    with pytest.raises(ValueError, match="itself"):
        sim.connect(r1, r1, first_connect_idx=-1, second_connect_idx=10)


def test_finalize_twice_and_step_before_finalize():
    sim = Sim()
    sim.append(arm())
    with pytest.raises(RuntimeError, match="finalize"):
        ea.PositionVerlet().step(sim, 0.0, 1e-4)
    sim.finalize()
    with pytest.raises(RuntimeError, match="twice"):
        sim.finalize()
    with pytest.raises(RuntimeError, match="finalized"):
        sim.append(arm())


def test_integrate_bad_arguments():
    sim = Sim()
    sim.append(arm())
    sim.finalize()
    with pytest.raises(ValueError, match="final_time"):
        ea.integrate(ea.PositionVerlet(), sim, -1.0, 10, progress_bar=False)
    with pytest.raises(ValueError, match="n_steps"):
        ea.integrate(ea.PositionVerlet(), sim, 1.0, 0, progress_bar=False)


def test_damper_time_step_mismatch_warns():
    sim = Sim()
    rod = arm()
    sim.append(rod)
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=1.0, time_step=1e-3)
    sim.finalize()
    with pytest.warns(UserWarning, match="time_step"):
        ea.integrate(ea.PositionVerlet(), sim, 0.001, 10, progress_bar=False)


def test_spline_points_of_wrong_length():
    with pytest.raises(ValueError, match="points_func_array"):
        ea.MuscleTorquesWithVaryingBetaSplines(1.0, 4, [0.1, 0.2], 1.0, "normal")
    with pytest.raises(ValueError, match="direction"):
        ea.MuscleTorquesWithVaryingBetaSplines(1.0, 4, [0.1] * 4, 1.0, "sideways")


# ---- NotImplementedError surface: named, never silently ignored ----


class MyBC(ea.ConstraintBase):
    def constrain_values(self, system, time):
        pass


class MyJoint(ea.FreeJoint):
    def apply_forces(self, system_one, index_one, system_two, index_two):
        pass


class MyDamper(ea.DamperBase):
    def dampen_rates(self, system, time):
        pass


def test_unsupported_features_raise_not_implemented():
    sim = Sim()
    r1, r2 = arm(), arm()
    sim.append(r1)
    sim.append(r2)
    for name in ("RigidBodyBase", "RayleighDissipation"):
        with pytest.raises(NotImplementedError, match=name):
            getattr(ea, name)()
    with pytest.raises(NotImplementedError, match="Cylinder"):
        sim.append(elastica.Cylinder(START, DIR, NORMAL, 1.0, 0.1, 1000.0))


@pytest.mark.parametrize(
    "register,match",
    [
        (lambda s, a, b: s.constrain(a).using(MyBC), "MyBC"),
        (lambda s, a, b: s.connect(a, b, -1, 0).using(MyJoint, k=1.0, nu=0.0), "MyJoint"),
        (lambda s, a, b: s.dampen(a).using(MyDamper), "MyDamper"),
    ],
)
def test_unsupported_user_operators_raise_at_finalize(register, match):
    sim = Sim()
    r1, r2 = arm(), arm()
    sim.append(r1)
    sim.append(r2)
    register(sim, r1, r2)
    with pytest.raises(NotImplementedError, match=match):
        sim.finalize()


def test_sampling_across_long_segments():
    # step_skip larger than the 5000-step segment the C++ loop runs between Python checks
    sim = Sim()
    rod = arm(4)
    sim.append(rod)
    log = []
    sim.collect_diagnostics(rod).using(Counter, step_skip=7000, log=log)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, 1.6, 16000, progress_bar=False)
    assert log == [0, 7000, 14000]


def test_do_step_interface_matches_integrate():
    def build():
        sim = Sim()
        rod = arm()
        sim.append(rod)
        sim.constrain(rod).using(
            ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
        )
        sim.add_forcing_to(rod).using(
            ea.UniformTorques, torque=1.0, direction=np.array([0.0, 1.0, 0.0])
        )
        sim.finalize()
        return sim, rod

    a, rod_a = build()
    stepper = ea.PEFRL()
    do_step, stages = ea.extend_stepper_interface(stepper, a)
    assert len(stages) == stepper.n_stages + 1
    t = np.float64(0.0)
    for _ in range(200):
        t = do_step(stepper, stages, a, t, 1e-4)
    b, rod_b = build()
    t_b = ea.integrate(ea.PEFRL(), b, 0.02, 200, progress_bar=False)
    assert abs(t - t_b) < 1e-15
    np.testing.assert_array_equal(rod_a.position_collection, rod_b.position_collection)
    assert np.max(np.abs(rod_a.position_collection[0] - arm().position_collection[0])) > 1e-6
    with pytest.raises(NotImplementedError):
        ea.extend_stepper_interface(object(), a)


def test_cpp_time_loop_releases_the_gil():
    import threading
    import time

    sim = Sim()
    rod = arm(4)
    sim.append(rod)
    sim.finalize()
    engine = sim._compiled.engine
    started, done = threading.Event(), threading.Event()

    def run():
        started.set()
        engine.advance(300_000, 1e-5, False)
        done.set()

    worker = threading.Thread(target=run)
    t_start = time.perf_counter()
    worker.start()
    started.wait()
    # This thread keeps running Python while the worker is inside advance() only if the GIL
    # is free; if advance held it, the loop would stall for the whole call (one big gap).
    first = last = time.perf_counter()
    max_gap = 0.0
    while not done.is_set():
        now = time.perf_counter()
        max_gap = max(max_gap, now - last)
        last = now
    worker.join()
    duration = time.perf_counter() - t_start
    assert duration > 0.05
    assert last - first > 0.5 * duration, (last - first, duration)  # ran alongside advance
    assert max_gap < 0.5 * duration, (max_gap, duration)  # and never stalled


def _spline_arm(points, recorder=None):
    sim = Sim()
    rod = arm()
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(
        ea.MuscleTorquesWithVaryingBetaSplines,
        base_length=1.0,
        number_of_control_points=4,
        points_func_array=points,
        muscle_torque_scale=20.0,
        direction="binormal",
        step_skip=10,
        max_rate_of_change_of_activation=0.1,
        torque_profile_recorder=recorder,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, 0.03, 300, progress_bar=False)
    return rod.position_collection.copy(), caught


def test_spline_muscles_python_path_equals_compiled_path():
    target = [0.5, -0.3, 0.8, 0.2]
    compiled, w1 = _spline_arm(list(target))
    callable_, w2 = _spline_arm(lambda t: np.array(target))
    recorder = {"time": [], "torque_mag": [], "element_position": []}
    recorded, w3 = _spline_arm(list(target), recorder)
    assert not [w for w in w1 if issubclass(w.category, ea.SlowPathWarning)]
    assert any(issubclass(w.category, ea.SlowPathWarning) for w in w2)
    assert any(issubclass(w.category, ea.SlowPathWarning) for w in w3)
    assert np.max(np.abs(compiled - arm().position_collection)) > 1e-4
    np.testing.assert_allclose(callable_, compiled, rtol=0, atol=1e-12)
    np.testing.assert_allclose(recorded, compiled, rtol=0, atol=1e-12)
    assert len(recorder["time"]) == 30 and recorder["torque_mag"][0].shape == (10,)
