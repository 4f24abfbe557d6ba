"""Rod methods callbacks call (centre of mass, energies) against pyelastica 1.0.0: the same
script under both imports, values recorded along the run must agree to 1e-9 m / 1e-9 m/s and
1e-12 relative for the energies."""

import importlib
import warnings

import numpy as np
import pytest

from helpers.elastica_scripts import simulator_class, small_rod

elastica = pytest.importorskip("elastica")

METHODS = (
    "compute_position_center_of_mass",
    "compute_velocity_center_of_mass",
    "compute_translational_energy",
    "compute_rotational_energy",
    "compute_bending_energy",
    "compute_shear_energy",
)


def _swinging_rod(ea, n_steps=1500, dt=2e-5):
    """A pinned, pre-curved rod falling under gravity with a twisting end torque: every energy
    term is non-zero."""

    Sim = simulator_class(ea, "Constraints", "Forcing")

    n = 15
    rest_kappa = np.zeros((3, n - 1))
    rest_kappa[0] = 1.5
    rod = ea.CosseratRod.straight_rod(
        n,
        np.zeros(3),
        np.array([0.0, 1.0, 0.0]),
        np.array([1.0, 0.0, 0.0]),
        0.6,
        0.015,
        1200.0,
        youngs_modulus=1e6,
        rest_kappa=rest_kappa,
    )
    sim = Sim()
    sim.append(rod)
    rod.velocity_collection[2] = np.linspace(0.0, 0.3, n + 1)
    rod.omega_collection[2] = 2.0
    sim.constrain(rod).using(
        ea.GeneralConstraint,
        constrained_position_idx=(0,),
        translational_constraint_selector=np.array([True, True, True]),
        rotational_constraint_selector=np.array([False, False, False]),
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    sim.add_forcing_to(rod).using(
        ea.UniformTorques, torque=1e-3, direction=np.array([0.0, 1.0, 0.0])
    )
    sim.finalize()
    values = {name: [getattr(rod, name)()] for name in METHODS}
    stepper, t = ea.PositionVerlet(), np.float64(0.0)
    for k in range(n_steps):
        t = stepper.step(sim, t, dt)
        if (k + 1) % 100 == 0:
            for name in METHODS:
                values[name].append(getattr(rod, name)())
    return {k: np.asarray(v, dtype=np.float64) for k, v in values.items()}


@pytest.fixture(scope="module")
def runs():
    out = []
    for name in ("elastica", "softkoop.elastica"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(_swinging_rod(importlib.import_module(name)))
    return out


@pytest.mark.parametrize("method", METHODS[:2])
def test_centre_of_mass_agrees(runs, method):
    ref, got = (r[method] for r in runs)
    assert got.shape == ref.shape == (16, 3)
    assert np.max(np.abs(ref[-1] - ref[0])) > 1e-4  # it moves
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "method",
    [
        *METHODS[2:5],
        pytest.param(
            METHODS[5],
            marks=pytest.mark.xfail(
                strict=True,
                reason=(
                    "σ − σ⁰ is ~1e-4 here, so the round-off by which the two engines' states differ "
                    "(~1e-16 m) gives the shear energy ~3e-12 relative; the formula itself agrees to "
                    "round-off (test_methods_are_pyelastica_formulas)"
                ),
            ),
        ),
    ],
)
def test_energy_agrees(runs, method):
    ref, got = (r[method] for r in runs)
    assert got.shape == ref.shape == (16,)
    assert np.all(ref[1:] > 0.0)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)


def test_methods_before_finalize_match_pyelastica():
    import softkoop.elastica as sk

    def rod(ea):
        r = small_rod(ea, 6)
        r.velocity_collection[0] = np.arange(7.0)
        r.omega_collection[1] = 1.0
        return r

    a, b = rod(elastica), rod(sk)
    for name in METHODS:
        np.testing.assert_allclose(
            getattr(b, name)(), getattr(a, name)(), rtol=1e-14, atol=1e-300, err_msg=name
        )


def test_methods_are_pyelastica_formulas():
    """PyElastica's own RodEnergy methods applied to a softkoop rod after a run (live engine
    views) give our methods' values."""
    from elastica.rod.energy import RodEnergy

    import softkoop.elastica as sk

    Sim = simulator_class(sk, "Forcing")

    rest_kappa = np.zeros((3, 7))
    rest_kappa[1] = 0.8
    rod = sk.CosseratRod.straight_rod(
        8,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        0.4,
        0.02,
        1000.0,
        youngs_modulus=1e6,
        rest_kappa=rest_kappa,
    )
    # A drift across the plane of the fall: without it the centre of mass' x and z components
    # are zero up to round-off (a free rod's internal forces sum to zero), not values to compare.
    rod.velocity_collection[0] += 0.01
    rod.velocity_collection[2] += 0.02
    sim = Sim()
    sim.append(rod)
    sim.add_forcing_to(rod).using(sk.GravityForces)
    sim.finalize()
    sk.integrate(sk.PositionVerlet(), sim, 2e-3, 100, progress_bar=False)
    for name in METHODS:
        ours, theirs = getattr(rod, name)(), getattr(RodEnergy, name)(rod)
        assert np.all(np.asarray(theirs) != 0.0), name
        np.testing.assert_allclose(ours, theirs, rtol=1e-15, atol=0, err_msg=name)
