"""Rod–plane contact against pyelastica 1.0.0: the same short scripts (a snake on a plane, a rod
falling onto a plane) run under both packages; the recorded callback data must agree."""

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers import contact_scripts as scripts

elastica = pytest.importorskip("elastica")

DT = 1e-4


def _snake(ea, n_steps=4000, n_elem=20, tilt=0.0, slip_velocity_tol=1e-8):
    """A continuum-snake-shaped script: gravity, a travelling muscle wave with spline envelope,
    damping and anisotropic friction on the ground plane."""

    class Snake(ea.BaseSystemCollection, ea.Forcing, ea.Damping, ea.Contact, ea.CallBacks):
        pass

    sim = Snake()
    base_length, radius = 0.35, 0.025
    normal = np.array([0.0, 1.0, 0.0])
    direction = np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    E = 1e4
    rod = ea.CosseratRod.straight_rod(
        n_elem,
        np.zeros(3),
        direction,
        normal,
        base_length,
        radius,
        1000.0,
        youngs_modulus=E,
        shear_modulus=E / 3.0,
    )
    sim.append(rod)
    plane = ea.Plane(plane_origin=np.array([0.0, -radius, 0.0]), plane_normal=normal)
    sim.append(plane)
    gravity = 9.80665
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, -gravity, 0.0]))
    period = 0.5
    sim.add_forcing_to(rod).using(
        ea.MuscleTorques,
        base_length=base_length,
        b_coeff=np.array([3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3, 3.6e-3, 3.5e-3]),
        period=period,
        wave_number=2.0 * np.pi / base_length,
        phase_shift=0.0,
        rest_lengths=rod.rest_lengths,
        ramp_up_time=0.05,
        direction=normal,
        with_spline=True,
    )
    froude = 0.1
    mu = base_length / (period * period * np.abs(gravity) * froude)
    kinetic = np.array([mu, 1.5 * mu, 2.0 * mu])
    sim.detect_contact_between(rod, plane).using(
        ea.RodPlaneContactWithAnisotropicFriction,
        k=1.0,
        nu=1e-6,
        slip_velocity_tol=slip_velocity_tol,
        static_mu_array=2.0 * kinetic,
        kinetic_mu_array=kinetic,
    )
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=2e-3, time_step=DT)
    return sim, rod, n_steps


def _sliding_rod(ea, n_steps=1500, n_elem=12):
    """A rod lying on a plane, thrown along and across its axis while spinning: kinetic
    friction forward/backward and sideways (rolling) until it slows down."""

    class Slide(ea.BaseSystemCollection, ea.Forcing, ea.Contact, ea.CallBacks):
        pass

    sim = Slide()
    radius = 0.01
    rod = ea.CosseratRod.straight_rod(
        n_elem,
        np.array([0.0, 0.0, radius]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
        radius,
        1000.0,
        youngs_modulus=1e5,
    )
    rod.velocity_collection[0, :] = 0.6
    rod.velocity_collection[1, :] = 0.3 + 0.5 * np.linspace(0.0, 1.0, n_elem + 1)
    rod.omega_collection[2, :] = 4.0
    sim.append(rod)
    plane = ea.Plane(plane_origin=np.zeros(3), plane_normal=np.array([0.0, 0.0, 1.0]))
    sim.append(plane)
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.80665]))
    sim.detect_contact_between(rod, plane).using(
        ea.RodPlaneContactWithAnisotropicFriction,
        k=100.0,
        nu=0.1,
        slip_velocity_tol=1e-4,
        static_mu_array=np.array([0.8, 1.2, 1.6]),
        kinetic_mu_array=np.array([0.4, 0.6, 0.8]),
    )
    return sim, rod, n_steps


def _falling_rod(ea, n_steps=1500, n_elem=12, contact=True, plane_first=False):
    """A tilted rod dropped onto a plane (normal response, spring and damper only)."""

    class Drop(ea.BaseSystemCollection, ea.Forcing, ea.Contact, ea.CallBacks):
        pass

    sim = Drop()
    radius = 0.01
    rod = ea.CosseratRod.straight_rod(
        n_elem,
        np.array([0.0, 0.0, 0.012]),
        np.array([np.cos(0.2), 0.0, np.sin(0.2)]),
        np.array([-np.sin(0.2), 0.0, np.cos(0.2)]),
        0.3,
        radius,
        1000.0,
        youngs_modulus=1e6,
    )
    rod.velocity_collection[2, :] = -0.5
    plane = ea.Plane(plane_origin=np.zeros(3), plane_normal=np.array([0.0, 0.0, 1.0]))
    for system in (plane, rod) if plane_first else (rod, plane):
        sim.append(system)
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.80665]))
    if contact:
        sim.detect_contact_between(rod, plane).using(ea.RodPlaneContact, k=50.0, nu=0.05)
    return sim, rod, n_steps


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


def test_snake_on_plane_matches_pyelastica():
    # slip_velocity_tol = 1e-2 m/s: below it the static friction law holds. With the upstream
    # example's 1e-8 the trajectory hinges on the sign of velocities of that size, so rounding
    # alone (a last-digit nudge of one velocity under pyelastica itself) moves the rod far more
    # than 1e-9 m; no implementation can match such a run unless bit-identical (docs/elastica.md).
    xr, xs, vr, vs, er, es = _compare(_snake, slip_velocity_tol=1e-2)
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
