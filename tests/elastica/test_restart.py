"""save_state / load_state: PyElastica 1.0.0's restart files. A softkoop run restarted from its
own file is bit-identical to the uninterrupted run; files cross between softkoop and pyelastica
in both directions, and a pyelastica restart continued by softkoop (and the other way round)
follows pyelastica's own restart to 1e-9 m, including the damping its load_state applies."""

import json
import os

import numpy as np
import pytest

elastica = pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers.elastica_comparison import engine, straight_rod  # noqa: E402

DT = 1e-4
N = 400  # steps before and after the restart


def _script(ea, damped):
    """A clamped rod under gravity and a sinusoidal end force (twists both branches of the
    forcing across the restart point)."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks):
        pass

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

    class Sim(sk.BaseSystemCollection, sk.Constraints):
        pass

    fresh = Sim()
    fresh.append(straight_rod(sk, n=12, length=0.5, radius=0.01))
    with pytest.raises(RuntimeError, match="finalize"):
        sk.load_state(fresh, directory=str(tmp_path))
    other = Sim()
    other.append(straight_rod(sk, n=8))
    other.finalize()
    with pytest.raises(ValueError, match="n_nodes"):
        sk.load_state(other, directory=str(tmp_path))


def test_restart_files_refuse_systems_that_are_not_rods(tmp_path):
    """A Plane (or a rigid body) in the simulator: save_state and load_state raise, naming the
    system, before a file is written."""

    class Sim(sk.BaseSystemCollection, sk.Constraints, sk.Contact):
        pass

    sim = Sim()
    rod = straight_rod(sk, n=8)
    sim.append(rod)
    sim.append(sk.Plane(plane_origin=np.zeros(3), plane_normal=np.array([0.0, 1.0, 0.0])))
    sim.finalize()
    target = tmp_path / "saved"
    with pytest.raises(NotImplementedError, match="system 1 \\(Plane\\)"):
        sk.save_state(sim, directory=str(target))
    assert not target.exists()
    with pytest.raises(NotImplementedError, match="load_state of system 1"):
        sk.load_state(sim, directory=str(target))
