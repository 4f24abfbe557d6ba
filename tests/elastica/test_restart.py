"""save_state / load_state: PyElastica 1.0.0's restart files. A softkoop run restarted from its
own file is bit-identical to the uninterrupted run; files cross between softkoop and pyelastica
in both directions, and a pyelastica restart continued by softkoop (and the other way round)
follows pyelastica's own restart to 1e-9 m, including the damping its load_state applies; the
same for free and held rigid bodies and planes."""

import json
import os

import numpy as np
import pytest

elastica = pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers import contact_scripts as scripts  # noqa: E402
from helpers.elastica_comparison import engine, straight_rod  # noqa: E402
from helpers.elastica_scripts import simulator_class  # noqa: E402

DT = 1e-4
N = 400  # steps before and after the restart


def _script(ea, damped):
    """A clamped rod under gravity and a sinusoidal end force (twists both branches of the
    forcing across the restart point)."""

    Sim = simulator_class(ea, "Constraints", "Forcing", "Damping", "CallBacks")

    sim = Sim()
    rod = straight_rod(ea, n=12, length=0.5, radius=0.01)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.81, 0.0]))
    sim.add_forcing_to(rod).using(
        ea.EndpointForcesSinusoidal,
        0.0,
        2e-3,
        ramp_up_time=0.03,
        tangent_direction=np.array([1.0, 0, 0]),
    )
    if damped:
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.3, time_step=DT)
    sim.finalize()
    return sim, rod


def _steps(ea, sim, t, n):
    stepper = ea.PositionVerlet()
    for _ in range(n):
        t = stepper.step(sim, t, DT)
    return t


def _restarted(writer, reader, directory, damped):
    """Run N steps under ``writer``, save, build the script under ``reader``, load, run N more."""
    sim, _ = _script(engine(writer), damped)
    t = _steps(engine(writer), sim, np.float64(0.0), N)
    engine(writer).save_state(sim, directory=str(directory), time=t)
    sim2, rod2 = _script(engine(reader), damped)
    t2 = engine(reader).load_state(sim2, directory=str(directory))
    assert t2 == t
    _steps(engine(reader), sim2, np.float64(t2), N)
    return rod2


def test_restart_is_bit_identical_to_the_uninterrupted_run(tmp_path):
    sim, rod = _script(sk, damped=False)
    _steps(sk, sim, np.float64(0.0), 2 * N)
    restarted = _restarted("softkoop.elastica", "softkoop.elastica", tmp_path, damped=False)
    assert np.max(np.abs(rod.position_collection[1])) > 1e-4  # the rod moved
    for name in (
        "position_collection",
        "velocity_collection",
        "director_collection",
        "omega_collection",
    ):
        np.testing.assert_array_equal(getattr(restarted, name), getattr(rod, name), err_msg=name)


def test_files_have_pyelastica_layout(tmp_path):
    for name, sub in (("elastica", "ref"), ("softkoop.elastica", "ours")):
        sim, _ = _script(engine(name), damped=False)
        engine(name).save_state(sim, directory=str(tmp_path / sub), time=np.float64(0.25))
    for sub in ("ref", "ours"):
        with open(tmp_path / sub / "meta.json") as f:
            assert json.load(f) == {"time": 0.25}
    # pyelastica also dumps its memory block (which its load_state skips); softkoop has none.
    ref_files = [f for f in os.listdir(tmp_path / "ref") if not f.startswith("MemoryBlock")]
    assert (
        sorted(os.listdir(tmp_path / "ours"))
        == sorted(ref_files)
        == [
            "CosseratRod_0.npz",
            "meta.json",
        ]
    )
    with (
        np.load(tmp_path / "ref" / "CosseratRod_0.npz") as ref,
        np.load(tmp_path / "ours" / "CosseratRod_0.npz") as ours,
    ):
        assert sorted(ours.files) == sorted(ref.files)
        for k in ref.files:
            assert ours[k].shape == ref[k].shape, k
            if k.endswith("_collection"):  # state straight after finalize: equal to 1e-15
                np.testing.assert_allclose(ours[k], ref[k], rtol=0, atol=1e-15, err_msg=k)


@pytest.mark.parametrize(
    "writer,reader", [("elastica", "softkoop.elastica"), ("softkoop.elastica", "elastica")]
)
def test_restart_crosses_engines(tmp_path, writer, reader):
    ref = _restarted("elastica", "elastica", tmp_path / "ref", damped=True)
    got = _restarted(writer, reader, tmp_path / "cross", damped=True)
    np.testing.assert_allclose(got.position_collection, ref.position_collection, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.velocity_collection, ref.velocity_collection, rtol=0, atol=1e-9)


def test_load_state_needs_a_finalized_simulator_of_the_same_size(tmp_path):
    sim, _ = _script(sk, damped=False)
    sk.save_state(sim, directory=str(tmp_path))

    Sim = simulator_class(sk, "Constraints")

    fresh = Sim()
    fresh.append(straight_rod(sk, n=12, length=0.5, radius=0.01))
    with pytest.raises(RuntimeError, match="finalize"):
        sk.load_state(fresh, directory=str(tmp_path))
    other = Sim()
    other.append(straight_rod(sk, n=8))
    other.finalize()
    with pytest.raises(ValueError, match="n_nodes"):
        sk.load_state(other, directory=str(tmp_path))


def _bodies_script(ea):
    """A rod falling onto a free cylinder (gravity on both, contact), a held sphere and a plane
    under the rod (rod-plane contact): every kind of system a restart file holds."""
    sim, rod, cylinder, _ = scripts.rod_on_body(ea, fixed=False)
    sphere = ea.Sphere(center=np.array([0.5, 0.5, 0.0]), base_radius=0.02, density=700.0)
    sim.append(sphere)
    sim.constrain(sphere).using(
        ea.FixedConstraint, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    plane = ea.Plane(plane_origin=np.array([0.0, 0.0, -0.2]), plane_normal=np.array([0, 0, 1.0]))
    sim.append(plane)
    sim.detect_contact_between(rod, plane).using(ea.RodPlaneContact, k=1e3, nu=1.0)
    sim.add_forcing_to(cylinder).using(ea.GravityForces, acc_gravity=np.array([0, 0, -9.80665]))
    sim.finalize()
    return sim, rod, cylinder


def _bodies_restarted(writer, reader, directory):
    sim, _, _ = _bodies_script(engine(writer))
    t = _steps(engine(writer), sim, np.float64(0.0), N)
    engine(writer).save_state(sim, directory=str(directory), time=t)
    sim2, rod2, cylinder2 = _bodies_script(engine(reader))
    assert engine(reader).load_state(sim2, directory=str(directory)) == t
    _steps(engine(reader), sim2, t, N)
    return rod2, cylinder2


_BODY_STATE = (
    "position_collection",
    "velocity_collection",
    "director_collection",
    "omega_collection",
)


def test_restart_with_bodies_and_planes_is_bit_identical(tmp_path):
    sim, rod, cylinder = _bodies_script(sk)
    x0 = cylinder.position_collection.copy()
    _steps(sk, sim, np.float64(0.0), 2 * N)
    rod2, cylinder2 = _bodies_restarted("softkoop.elastica", "softkoop.elastica", tmp_path)
    assert np.max(np.abs(cylinder.position_collection - x0)) > 1e-4  # the free body moved
    for name in _BODY_STATE:
        np.testing.assert_array_equal(getattr(cylinder2, name), getattr(cylinder, name), name)
        np.testing.assert_array_equal(getattr(rod2, name), getattr(rod, name), err_msg=name)


@pytest.mark.parametrize(
    "writer,reader", [("elastica", "softkoop.elastica"), ("softkoop.elastica", "elastica")]
)
def test_restart_with_bodies_crosses_engines(tmp_path, writer, reader):
    ref_rod, ref_body = _bodies_restarted("elastica", "elastica", tmp_path / "ref")
    rod, body = _bodies_restarted(writer, reader, tmp_path / "cross")
    for name in _BODY_STATE:
        np.testing.assert_allclose(getattr(body, name), getattr(ref_body, name), 0, 1e-9, name)
    for name in ("position_collection", "velocity_collection"):
        np.testing.assert_allclose(getattr(rod, name), getattr(ref_rod, name), 0, 1e-9, name)


def test_body_and_plane_files_have_pyelastica_layout(tmp_path):
    for name, sub in (("elastica", "ref"), ("softkoop.elastica", "ours")):
        sim, _, _ = _bodies_script(engine(name))
        engine(name).save_state(sim, directory=str(tmp_path / sub))
    ref_files = sorted(f for f in os.listdir(tmp_path / "ref") if not f.startswith("MemoryBlock"))
    assert sorted(os.listdir(tmp_path / "ours")) == ref_files
    assert ref_files == [
        "CosseratRod_0.npz", "Cylinder_1.npz", "Plane_3.npz", "Sphere_2.npz", "meta.json",
    ]  # fmt: skip
    for f in ref_files[1:-1]:
        with np.load(tmp_path / "ref" / f) as ref, np.load(tmp_path / "ours" / f) as ours:
            assert sorted(ours.files) == sorted(ref.files), f
            for k in ref.files:
                assert ours[k].shape == ref[k].shape, (f, k)
                np.testing.assert_allclose(ours[k], ref[k], rtol=1e-15, atol=1e-15, err_msg=k)


def test_load_state_refuses_other_planes_and_bodies(tmp_path):
    """What the engine took at finalize (a plane, a body's mass) must match the file."""
    sim, _, _ = _bodies_script(sk)
    sk.save_state(sim, directory=str(tmp_path))
    for f, key in (("Plane_3.npz", "normal"), ("Cylinder_1.npz", "mass")):
        with np.load(tmp_path / f) as data:
            entries = dict(data)
        entries[key] = entries[key] * 0.5
        np.savez(tmp_path / f, **entries)
        with pytest.raises(ValueError, match=key):
            sk.load_state(_bodies_script(sk)[0], directory=str(tmp_path))
        entries[key] = entries[key] * 2.0
        np.savez(tmp_path / f, **entries)
    sk.load_state(_bodies_script(sk)[0], directory=str(tmp_path))  # restored: loads again


def test_restart_files_refuse_a_system_they_cannot_hold(tmp_path):
    """A user system next to a rod: save_state raises NotImplementedError naming the system
    before a file is written. The simulator's append refuses such systems, so a collection
    that reports one through systems() stands in for it."""

    class UserSystem:
        pass

    class Collection:
        def systems(self):
            return iter([straight_rod(sk, n=8), UserSystem()])

    target = tmp_path / "saved"
    with pytest.raises(NotImplementedError, match="save_state of system 1 \\(UserSystem\\)"):
        sk.save_state(Collection(), directory=str(target))
    assert not target.exists()


@pytest.mark.parametrize(
    "values",
    [[1, 1], [1, 2], [], [1, 1, 2, 2], ["a", "a", "a"], [np.float64(0.5), 0.5]],
)
def test_all_equal_is_pyelastica_s(values):
    pytest.importorskip("elastica")
    from elastica.restart import all_equal as theirs

    from softkoop.elastica.restart import all_equal

    assert bool(all_equal(values)) == bool(theirs(values))
    assert all_equal([1, 1]) and not all_equal([1, 2]) and all_equal([])
