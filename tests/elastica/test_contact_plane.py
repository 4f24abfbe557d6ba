"""Rod–plane contact against pyelastica 1.0.0: the same short scripts (a snake on a plane, a rod
falling onto a plane) run under both packages; the recorded callback data must agree."""

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers import contact_scripts as scripts

elastica = pytest.importorskip("elastica")

DT = scripts.DT


_snake = scripts.snake


_sliding_rod = scripts.sliding_rod


_falling_rod = scripts.falling_rod


def plane_of(sim):
    return next(s for s in sim if not hasattr(s, "n_elems"))


def _run(ea, build, every=100, stepper="PositionVerlet", **kwargs):
    sim, rod, n_steps = build(ea, **kwargs)
    store = scripts.record(
        ea,
        sim,
        rod,
        every,
        lambda r: (
            r.position_collection.copy(),
            r.velocity_collection.copy(),
            r.compute_translational_energy(),
        ),
    )
    scripts.integrate(ea, sim, n_steps, DT, stepper)
    return scripts.columns(store)


def _compare(build, **kwargs):
    xr, vr, er = _run(elastica, build, **kwargs)
    xs, vs, es = _run(sk, build, **kwargs)
    assert xs.shape == xr.shape
    return xr, xs, vr, vs, er, es


# n_elem = 21: the contact kernels take elements two at a time; an odd count has a last one alone.
@pytest.mark.parametrize("n_elem", [20, 21])
def test_snake_on_plane_matches_pyelastica(n_elem):
    # slip_velocity_tol = 1e-2 m/s: below it the static friction law holds. With the upstream
    # example's 1e-8 the trajectory hinges on the sign of velocities of that size, so rounding
    # alone (a last-digit nudge of one velocity under pyelastica itself) moves the rod far more
    # than 1e-9 m; no implementation can match such a run unless bit-identical (docs/elastica.md).
    xr, xs, vr, vs, er, es = _compare(_snake, n_elem=n_elem, slip_velocity_tol=1e-2)
    # The snake moves: the comparison is not of a rod at rest.
    assert np.abs(xr[-1] - xr[0]).max() > 1e-3
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vs, vr, rtol=0, atol=1e-8)
    np.testing.assert_allclose(es, er, rtol=1e-12, atol=1e-12 * er.max())


# PEFRL over 600 steps only: later in this run a rounding-level nudge under pyelastica itself
# already flips the slip state of some element (the run becomes ill-conditioned).
@pytest.mark.parametrize("stepper,n_steps", [("PositionVerlet", 1500), ("PEFRL", 600)])
def test_rod_sliding_on_plane_matches_pyelastica(stepper, n_steps):
    xr, xs, vr, vs, er, es = _compare(_sliding_rod, stepper=stepper, n_steps=n_steps)
    # Friction slowed the rod down, and it is still sliding (kinetic regime throughout).
    assert er[-1] < 0.8 * er[0] and er[-1] > 0.0
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vs, vr, rtol=0, atol=1e-8)
    np.testing.assert_allclose(es, er, rtol=1e-12, atol=1e-12 * er.max())


def test_tilted_snake_on_plane_matches_pyelastica():
    xr, xs, *_ = _compare(_snake, tilt=0.4, n_steps=800, slip_velocity_tol=1e-2)
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)


@pytest.mark.parametrize("plane_first", [False, True])
def test_rod_falling_on_plane_matches_pyelastica(plane_first):
    xr, xs, vr, vs, er, es = _compare(_falling_rod, plane_first=plane_first)
    # The rod reached the plane and bounced: its lowest point went down, then came back.
    z_min = xr[:, 2, :].min(axis=1)
    assert z_min.min() < 0.0105 and z_min[-1] > z_min.min()
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(es, er, rtol=1e-12, atol=1e-12 * er.max())


def test_user_contact_runs_on_the_slow_path():
    """A NoContact subclass with its own apply_contact (a plain penalty spring in numpy) runs
    at every stage, as under pyelastica."""

    def run(ea):
        class Spring(ea.NoContact):
            @property
            def _allowed_system_two(self):
                return [ea.Plane]

            def apply_contact(self, system_one, system_two, time=0.0):
                x = system_one.position_collection
                f = 50.0 * np.maximum(system_one.radius - 0.5 * (x[2, 1:] + x[2, :-1]), 0.0)
                system_one.external_forces[2, :-1] += 0.5 * f
                system_one.external_forces[2, 1:] += 0.5 * f

        sim, rod, n = _falling_rod(ea, n_steps=600, contact=False)
        sim.detect_contact_between(rod, plane_of(sim)).using(Spring)
        store = scripts.record(ea, sim, rod, 50, lambda r: r.position_collection.copy())
        scripts.integrate(ea, sim, n, DT)
        return np.array(store)

    xr = run(elastica)
    with pytest.warns(sk.SlowPathWarning, match="Spring"):
        xs = run(sk)
    assert xr[:, 2, :].min() < 0.0095  # it pressed into the spring
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)


def test_plane_arguments_are_checked():
    with pytest.raises(ValueError, match="unit vector"):
        sk.Plane(np.zeros(3), np.array([0.0, 0.0, 2.0]))
    with pytest.raises(AssertionError):  # what pyelastica raises too
        sk.Plane(np.zeros(3), np.array([0.0, 1.0, 1.0]))
    plane = sk.Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    assert plane.origin.shape == (3, 1) and plane.normal.shape == (3,)


def test_contact_needs_a_rod_and_a_plane():
    sim, rod, _ = _falling_rod(sk, contact=False)
    sim.detect_contact_between(plane_of(sim), rod).using(sk.RodPlaneContact, k=1.0, nu=0.0)
    with pytest.raises(TypeError, match="must be derived from"):
        sim.finalize()


def test_forcing_on_a_plane_is_rejected():
    sim, rod, _ = _falling_rod(sk)
    sim.add_forcing_to(plane_of(sim)).using(sk.GravityForces)
    with pytest.raises(TypeError, match="not a rod"):
        sim.finalize()
