"""EndpointForcesSinusoidal in the C++ engine against pyelastica 1.0.0, in the shape of the
upstream joint examples: a clamped rod, a second rod hanging on it by a joint, the sinusoidal
force on the free end (pull first, then rotating in the plane normal to the rod)."""

import numpy as np
import pytest

pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers.elastica_comparison import assert_same_motion, recorder, run_both, straight_rod  # noqa: E402
from helpers.elastica_scripts import simulator_class  # noqa: E402

DT = 1e-4


def _jointed_rods(ea, joint, n_steps=3000):
    Sim = simulator_class(ea, "Constraints", "Connections", "Forcing", "Damping", "CallBacks")

    sim = Sim()
    rod1 = straight_rod(ea, n=10, length=0.2, radius=0.01, direction=(0.0, 0.0, 1.0))
    rod2 = straight_rod(
        ea, n=10, length=0.2, radius=0.01, direction=(0.0, 0.0, 1.0), start=(0.0, 0.0, 0.2)
    )
    sim.append(rod1)
    sim.append(rod2)
    sim.constrain(rod1).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    if joint == "free":
        sim.connect(rod1, rod2, first_connect_idx=-1, second_connect_idx=0).using(
            ea.FreeJoint, k=1e4, nu=0.0
        )
    else:
        sim.connect(rod1, rod2, first_connect_idx=-1, second_connect_idx=0).using(
            ea.HingeJoint, k=1e4, nu=0.0, kt=1e-1, normal_direction=np.array([1.0, 0.0, 0.0])
        )
    sim.add_forcing_to(rod2).using(
        ea.EndpointForcesSinusoidal,
        start_force_mag=0.0,
        end_force_mag=5e-3,
        ramp_up_time=0.1,
        tangent_direction=np.array([0.0, 0.0, 1.0]),
        normal_direction=np.array([0.0, 1.0, 0.0]),
    )
    for rod in (rod1, rod2):
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.5, time_step=DT)
    store = {}
    sim.collect_diagnostics(rod2).using(recorder(ea, 100), step_skip=100, store=store)
    sim.finalize()
    stepper, t = ea.PositionVerlet(), np.float64(0.0)
    for _ in range(n_steps):  # the examples' own step loop
        t = stepper.step(sim, t, DT)
    return store


@pytest.mark.parametrize("joint", ["free", "hinge"])
def test_jointed_rods_follow_pyelastica(joint):
    ref, got = run_both(_jointed_rods, joint)
    assert got["time"][-1] > 0.25  # past the ramp: both branches of the forcing ran
    assert_same_motion(ref, got)


def test_defaults_and_roll_direction_match_pyelastica():
    import elastica

    ours, theirs = (
        sk.EndpointForcesSinusoidal(1.0, 2.0),
        elastica.EndpointForcesSinusoidal(1.0, 2.0),
    )
    np.testing.assert_array_equal(ours.normal_direction, theirs.normal_direction)
    np.testing.assert_array_equal(ours.roll_direction, theirs.roll_direction)
    assert ours.ramp_up_time == theirs.ramp_up_time == 0.0


def test_negative_ramp_up_time_is_refused():
    with pytest.raises(ValueError, match="ramp_up_time"):
        sk.EndpointForcesSinusoidal(1.0, 1.0, ramp_up_time=-1.0)


def test_bad_direction_names_the_argument():
    with pytest.raises(ValueError, match="normal_direction"):
        sk.EndpointForcesSinusoidal(1.0, 1.0, normal_direction=[0.0, 1.0])
