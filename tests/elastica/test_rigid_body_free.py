"""Free rigid bodies (Cylinder, Sphere) stepped by the engine, against pyelastica 1.0.0: a
sphere falling under gravity, a cylinder spinning torque-free, a rod hitting a free cylinder
or sphere (the reaction moves the body; linear momentum changes only by the rod's weight)."""

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers import contact_scripts as scripts
from helpers.elastica_scripts import simulator_class

elastica = pytest.importorskip("elastica")

DT = scripts.DT
G = np.array([0.0, 0.0, -9.80665])


def _far_rod(ea):
    """A rod far from every body (the engine needs a rod)."""
    return ea.CosseratRod.straight_rod(
        4, np.array([5.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]),
        0.1, 0.005, 1000.0, youngs_modulus=1e5,
    )  # fmt: skip


def _body_alone(ea, body, gravity):
    """A simulator with ``body`` and a rod far away from it."""

    Sim = simulator_class(ea, "Constraints", "Forcing", "CallBacks")

    sim = Sim()
    sim.append(_far_rod(ea))
    sim.append(body)
    if gravity:
        sim.add_forcing_to(body).using(ea.GravityForces, acc_gravity=G)
    store = scripts.record(
        ea,
        sim,
        body,
        50,
        lambda b: (
            b.position_collection.copy(),
            b.velocity_collection.copy(),
            b.director_collection.copy(),
            b.omega_collection.copy(),
        ),
    )
    return sim, store


def _falling_sphere(ea, stepper):
    sphere = ea.Sphere(center=np.array([0.1, 0.2, 0.3]), base_radius=0.02, density=800.0)
    sphere.velocity_collection[:, 0] = [0.3, -0.1, 1.0]
    sim, store = _body_alone(ea, sphere, gravity=True)
    scripts.integrate(ea, sim, 1000, DT, stepper)
    return scripts.columns(store)


@pytest.mark.parametrize("stepper", ["PositionVerlet", "PEFRL"])
def test_free_sphere_falls_under_gravity(stepper):
    xr, vr, _, _ = _falling_sphere(elastica, stepper)
    xs, vs, qs, ws = _falling_sphere(sk, stepper)
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vs, vr, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(qs, np.broadcast_to(np.eye(3)[..., None], qs.shape))
    np.testing.assert_array_equal(ws, 0.0)
    if stepper == "PEFRL":
        return  # PyElastica's PEFRL accumulates the loads over its stages (zeroed once a step)
    # PositionVerlet is exact for a constant acceleration: x0 + v0 t + g t² / 2.
    t = np.arange(len(xs)) * 50 * DT
    v0 = np.array([0.3, -0.1, 1.0])
    exact = np.array([0.1, 0.2, 0.3]) + np.outer(t, v0) + 0.5 * np.outer(t * t, G)
    np.testing.assert_allclose(xs[..., 0], exact, rtol=0, atol=1e-12)


def _spinning_cylinder(ea, stepper):
    cylinder = ea.Cylinder(
        start=np.array([0.0, 0.0, 0.0]),
        direction=np.array([0.0, 0.6, 0.8]),
        normal=np.array([1.0, 0.0, 0.0]),
        base_length=0.2,
        base_radius=0.03,
        density=1000.0,
    )
    cylinder.omega_collection[:, 0] = [3.0, -1.0, 20.0]  # body frame, off the axis: it precesses
    sim, store = _body_alone(ea, cylinder, gravity=False)
    scripts.integrate(ea, sim, 2000, DT, stepper)
    return scripts.columns(store) + (cylinder.compute_rotational_energy(),)


@pytest.mark.parametrize("stepper", ["PositionVerlet", "PEFRL"])
def test_free_cylinder_spins_like_pyelastica(stepper):
    xr, _, qr, wr, er = _spinning_cylinder(elastica, stepper)
    xs, _, qs, ws, es = _spinning_cylinder(sk, stepper)
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(qs, qr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ws, wr, rtol=0, atol=1e-9)
    assert np.abs(ws[-1, :2] - ws[0, :2]).max() > 0.1  # the transport term turned ω
    assert es == pytest.approx(er, rel=1e-12)


def _rod_hits_body(ea, sphere, stepper="PositionVerlet"):
    sim, rod, body, n_steps = scripts.rod_on_body(ea, n_steps=1500, fixed=False, sphere=sphere)
    store = scripts.record(
        ea,
        sim,
        [rod, body],
        100,
        lambda s: (
            s[0].position_collection.copy(),
            s[1].position_collection.copy(),
            s[1].velocity_collection.copy(),
            s[1].omega_collection.copy(),
            (s[0].mass * s[0].velocity_collection).sum(axis=1) + s[1].mass * s[1].velocity_collection[:, 0],
        ),
    )  # fmt: skip
    scripts.integrate(ea, sim, n_steps, DT, stepper)
    return scripts.columns(store) + (rod.mass.sum(),)


@pytest.mark.parametrize(
    "sphere,stepper", [(False, "PositionVerlet"), (True, "PositionVerlet"), (False, "PEFRL")]
)
def test_rod_hits_free_body(sphere, stepper):
    xr, br, vr, wr, _, _ = _rod_hits_body(elastica, sphere, stepper)
    xs, bs, vs, ws, ps, m_rod = _rod_hits_body(sk, sphere, stepper)
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bs, br, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vs, vr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ws, wr, rtol=0, atol=1e-9)
    assert np.abs(vs[-1]).max() > 1e-3  # the rod pushed the body
    if not sphere:
        assert np.abs(ws[-1]).max() > 1e-3  # off-centre: it also turned the cylinder
    if stepper == "PEFRL":
        return  # its loads accumulate over the stages: no simple momentum balance
    # Contact is internal: the momentum changes only by the rod's weight m g t.
    t = np.arange(len(ps)) * 100 * DT
    np.testing.assert_allclose(ps - ps[0], np.outer(t, m_rod * G), rtol=0, atol=1e-12)


# The rod forcings PyElastica's classes apply to a rigid body (one node and one element).
BODY_FORCINGS = {
    "EndpointForces": lambda ea: (
        ea.EndpointForces, (np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.5])),
        dict(ramp_up_time=0.05),
    ),
    "UniformForces": lambda ea: (ea.UniformForces, (2.0, np.array([1.0, 0.0, 0.0])), {}),
    "UniformTorques": lambda ea: (ea.UniformTorques, (1e-3, np.array([0.3, 0.0, 1.0])), {}),
    "EndpointForcesSinusoidal": lambda ea: (
        ea.EndpointForcesSinusoidal, (0.5, 0.3),
        dict(ramp_up_time=0.05, tangent_direction=np.array([0.0, 0.0, 1.0]),
             normal_direction=np.array([0.0, 1.0, 0.0])),
    ),
}  # fmt: skip


def _forced_cylinder(ea, forcing, stepper):
    """A spinning, moving free cylinder under gravity and ``forcing`` (a BODY_FORCINGS key, or
    None for gravity alone)."""
    cylinder = ea.Cylinder(
        start=np.array([0.1, 0.0, 0.2]), direction=np.array([0.0, 0.6, 0.8]),
        normal=np.array([1.0, 0.0, 0.0]), base_length=0.2, base_radius=0.02, density=500.0,
    )  # fmt: skip
    cylinder.omega_collection[:, 0] = [0.3, 1.0, -0.5]
    cylinder.velocity_collection[:, 0] = [0.1, 0.0, 0.0]
    sim, store = _body_alone(ea, cylinder, gravity=True)
    if forcing is not None:
        cls, args, kwargs = BODY_FORCINGS[forcing](ea)
        sim.add_forcing_to(cylinder).using(cls, *args, **kwargs)
    scripts.integrate(ea, sim, 1500, DT, stepper)
    return scripts.columns(store)


@pytest.mark.parametrize("stepper", ["PositionVerlet", "PEFRL"])
@pytest.mark.parametrize("forcing", sorted(BODY_FORCINGS))
def test_forcings_on_a_free_body_match_pyelastica(forcing, stepper):
    ref = _forced_cylinder(elastica, forcing, stepper)
    got = _forced_cylinder(sk, forcing, stepper)
    for name, r, s in zip(("position", "velocity", "directors", "omega"), ref, got):
        np.testing.assert_allclose(s, r, rtol=0, atol=1e-9, err_msg=name)
    # The forcing acted, except UniformForces, whose end-node halves cancel it in PyElastica.
    unforced = _forced_cylinder(sk, None, stepper)
    change = max(np.abs(g - u).max() for g, u in zip(got, unforced))
    if forcing == "UniformForces":
        assert change < 1e-12
    else:
        assert change > 1e-3


def test_free_body_rejects_other_forcings():
    sim, store = _body_alone(sk, sk.Sphere(np.zeros(3), 0.02, 800.0), gravity=False)
    sim.add_forcing_to(sim[1]).using(sk.SlenderBodyTheory, dynamic_viscosity=1.0)
    with pytest.raises(NotImplementedError, match="SlenderBodyTheory.*UniformTorques"):
        sim.finalize()


def _cylinder_on_plane(ea, stepper):
    """A tilted free cylinder dropped with a sideways speed onto the plane z = 0."""

    Sim = simulator_class(ea, "Forcing", "Contact", "CallBacks")

    sim = Sim()
    sim.append(_far_rod(ea))
    cylinder = ea.Cylinder(
        start=np.array([0.0, 0.0, 0.02]),
        direction=np.array([0.0, 0.0, 1.0]),
        normal=np.array([1.0, 0.0, 0.0]),
        base_length=0.1,
        base_radius=0.02,
        density=1000.0,
    )
    cylinder.velocity_collection[:, 0] = [0.2, 0.0, -0.3]
    plane = ea.Plane(plane_origin=np.zeros(3), plane_normal=np.array([0.0, 0.0, 1.0]))
    sim.append(cylinder)
    sim.append(plane)
    sim.add_forcing_to(cylinder).using(ea.GravityForces, acc_gravity=G)
    sim.detect_contact_between(cylinder, plane).using(ea.CylinderPlaneContact, k=1e3, nu=5.0)
    store = scripts.record(
        ea, sim, cylinder, 100,
        lambda b: (b.position_collection.copy(), b.velocity_collection.copy()),
    )  # fmt: skip
    scripts.integrate(ea, sim, 3000, DT, stepper)
    return scripts.columns(store)


@pytest.mark.parametrize("stepper", ["PositionVerlet", "PEFRL"])
def test_cylinder_rests_on_plane_like_pyelastica(stepper):
    xr, vr = _cylinder_on_plane(elastica, stepper)
    xs, vs = _cylinder_on_plane(sk, stepper)
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vs, vr, rtol=0, atol=1e-9)
    # The plane stopped the fall: the centre ends near half a length above it, not below.
    assert xs[-1, 2, 0] > 0.04
    assert abs(xs[-1, 0, 0] - (0.2 * 0.3)) < 1e-9  # no friction: it keeps sliding along x


def test_engine_body_index_errors_name_the_argument_and_the_fix():
    """The engine's body-taking calls raise naming `body` (or `free_body`), the valid range and
    where a valid index comes from."""
    from softkoop._core.elastica import Engine

    e = Engine()
    with pytest.raises(ValueError, match=r"body: index 0 out of range \[0, 0\).*add_rigid_body"):
        e.add_rigid_body_gravity(0, np.array([0.0, 0.0, -9.81]))
    with pytest.raises(ValueError, match=r"body: index 3 out of range \[0, 0\)"):
        e.add_rigid_body_uniform_forces(3, np.zeros(3))
    with pytest.raises(ValueError, match=r"body: index -1 out of range"):
        e.body_view(-1, "position_collection")
