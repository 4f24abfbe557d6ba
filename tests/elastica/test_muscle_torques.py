"""MuscleTorques against pyelastica 1.0.0: the beta spline uses the coefficients exactly as
given (non-zero ends included) and ``period=np.inf`` is a static profile; the same snake-like
script under both imports must record the same motion to 1e-9 m."""

import importlib
import warnings

import numpy as np
import pytest

elastica = pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers.elastica_scripts import simulator_class  # noqa: E402

# Continuum-snake style coefficients: the ends are not zero.
B_COEFF = np.array([3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3, 3.6e-3, 3.5e-3])
N_ELEM = 20


def _muscles(ea, period, with_spline=True):
    rest_lengths = np.full(N_ELEM, 1.0 / N_ELEM)
    return ea.MuscleTorques(
        base_length=1.0,
        b_coeff=B_COEFF,
        period=period,
        wave_number=2 * np.pi,
        phase_shift=0.0,
        direction=np.array([0.0, 1.0, 0.0]),
        rest_lengths=rest_lengths,
        ramp_up_time=0.01,
        with_spline=with_spline,
    )


def test_spline_profile_keeps_the_end_coefficients():
    ours, ref = _muscles(sk, 1.0).my_spline, _muscles(elastica, 1.0).my_spline
    np.testing.assert_array_equal(ours, ref)
    assert abs(ours[-1]) > 1e-3  # the last coefficient shows at the tail


def test_infinite_period_is_a_static_profile():
    ours, ref = _muscles(sk, np.inf), _muscles(elastica, np.inf)
    assert ours.angular_frequency == ref.angular_frequency == 0.0


def _snake(ea, period, n_steps=800, dt=5e-5):
    Sim = simulator_class(ea, "Forcing", "Damping")

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        N_ELEM,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 1.0, 0.0]),
        1.0,
        0.025,
        1000.0,
        youngs_modulus=1e6,
        shear_modulus=1e6 / 3.0,
    )
    sim.append(rod)
    sim.add_forcing_to(rod).using(
        ea.MuscleTorques,
        base_length=1.0,
        b_coeff=B_COEFF,
        period=period,
        wave_number=2 * np.pi,
        phase_shift=0.0,
        direction=np.array([0.0, 1.0, 0.0]),
        rest_lengths=rod.rest_lengths,
        ramp_up_time=0.01,
        with_spline=True,
    )
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.2, time_step=dt)
    sim.finalize()
    positions, t = [rod.position_collection.copy()], 0.0
    for _ in range(n_steps // 100):  # integrate in segments, as scripts that plot do
        t = ea.integrate(
            ea.PositionVerlet(), sim, 100 * dt, 100, restart_time=t, progress_bar=False
        )
        positions.append(rod.position_collection.copy())
    return np.asarray(positions)


@pytest.mark.parametrize("period", [0.5, np.inf])
def test_snake_motion_agrees(period):
    runs = []
    for name in ("elastica", "softkoop.elastica"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs.append(_snake(importlib.import_module(name), period))
    ref, got = runs
    assert got.shape == ref.shape == (9, 3, N_ELEM + 1)
    assert np.max(np.abs(ref[-1] - ref[0])) > 1e-6  # the muscles move the rod
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
