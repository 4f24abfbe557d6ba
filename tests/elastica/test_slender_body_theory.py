"""SlenderBodyTheory in the C++ engine against pyelastica 1.0.0, in the shape of the upstream
flagella / muscular-swimmer examples: a free rod driven by travelling-wave MuscleTorques in a
viscous fluid."""

import numpy as np
import pytest

pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers.elastica_comparison import assert_same_motion, recorder, run_both, straight_rod  # noqa: E402
from helpers.elastica_scripts import simulator_class  # noqa: E402

DT = 5e-5


def _swimmer(ea, viscosity, n_steps=2000):
    Sim = simulator_class(ea, "Forcing", "Damping", "CallBacks")

    sim = Sim()
    rod = straight_rod(ea, n=20, length=1.0, radius=0.025)
    sim.append(rod)
    sim.add_forcing_to(rod).using(
        ea.MuscleTorques,
        base_length=1.0,
        b_coeff=np.array([0.0, 2e-2, 3e-2, 3e-2, 2e-2, 0.0]),
        period=0.2,
        wave_number=2 * np.pi,
        phase_shift=0.0,
        direction=np.array([0.0, 1.0, 0.0]),
        rest_lengths=rod.rest_lengths,
        ramp_up_time=0.01,
        with_spline=True,
    )
    if viscosity is not None:
        sim.add_forcing_to(rod).using(ea.SlenderBodyTheory, dynamic_viscosity=viscosity)
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.1, time_step=DT)
    store = {}
    sim.collect_diagnostics(rod).using(recorder(ea, 100), step_skip=100, store=store)
    sim.finalize()
    stepper, t = ea.PositionVerlet(), np.float64(0.0)
    for _ in range(n_steps):
        t = stepper.step(sim, t, DT)
    return store


def test_swimmer_follows_pyelastica():
    ref, got = run_both(_swimmer, 5.0)
    assert_same_motion(ref, got)
    # The fluid does change the motion (the comparison tests the drag, not just the muscles).
    dry = run_both(_swimmer, None)[1]
    assert np.max(np.abs(dry["velocity"][-1] - got["velocity"][-1])) > 1e-4


def test_viscosity_must_be_finite_and_non_negative():
    for bad in (-1.0, np.nan):
        with pytest.raises(ValueError, match="dynamic_viscosity"):
            sk.SlenderBodyTheory(bad)
