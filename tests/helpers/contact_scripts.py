"""The contact scripts (a snake on a plane, rods falling onto a plane or a fixed body, crossing
rods, a rod curling onto itself) and their recording helpers, shared by the contact tests
(tests/elastica/test_contact_*.py) and benchmarks/bench_contact.py: each takes ``ea`` =
pyelastica or softkoop.elastica and returns the simulator, its rod(s) and the step count."""

import numpy as np

DT = 1e-4  # [s], the time step of every script here


def record(ea, sim, system, every, sample):
    """Register a callback on ``system`` (a rod or a list of systems) that appends
    ``sample(system)`` every ``every`` steps; returns the list it fills."""
    store = []

    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip):
            super().__init__()
            self.step_skip = step_skip

        def make_callback(self, system, time, current_step):
            if current_step % self.step_skip == 0:
                store.append(sample(system))

    sim.collect_diagnostics(system).using(Record, step_skip=every)
    return store


def integrate(ea, sim, n_steps, dt, stepper="PositionVerlet"):
    """finalize, then ``n_steps`` steps of ``dt`` [s] with ``stepper`` (PositionVerlet | PEFRL)."""
    sim.finalize()
    ea.integrate(getattr(ea, stepper)(), sim, n_steps * dt, n_steps, progress_bar=False)


def columns(store):
    """The recorded tuples as one array per field."""
    return tuple(np.array([r[k] for r in store]) for k in range(len(store[0])))


def snake(ea, n_steps=4000, n_elem=20, tilt=0.0, slip_velocity_tol=1e-8):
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


def sliding_rod(ea, n_steps=1500, n_elem=12):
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


def falling_rod(ea, n_steps=1500, n_elem=12, contact=True, plane_first=False):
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


def crossing_rods(ea, n_steps=2000, contact=True, body_first=False):
    """Rod one along x, rod two along y above it, thrown down onto it (no gravity);
    ``body_first``: a held sphere, away from the rods, is the first system."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Contact, ea.CallBacks):
        pass

    sim = Sim()
    one = ea.CosseratRod.straight_rod(
        10,
        np.array([-0.15, 0.0, 0.0]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
        0.01,
        1000.0,
        youngs_modulus=1e5,
    )
    two = ea.CosseratRod.straight_rod(
        8,
        np.array([0.02, -0.1, 0.03]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.2,
        0.008,
        1000.0,
        youngs_modulus=1e5,
    )
    two.velocity_collection[2, :] = -0.4
    two.velocity_collection[0, :] = 0.05
    if body_first:
        ball = ea.Sphere(center=np.array([1.0, 1.0, 1.0]), base_radius=0.05, density=1000.0)
        sim.append(ball)
        sim.constrain(ball).using(
            ea.FixedConstraint, constrained_position_idx=(0,), constrained_director_idx=(0,)
        )
    sim.append(one)
    sim.append(two)
    sim.constrain(one).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    if contact:
        sim.detect_contact_between(one, two).using(ea.RodRodContact, k=2e3, nu=1.0)
    return sim, (one, two), n_steps


def curling_rod(ea, n_steps=3000, contact=True):
    """A soft rod whose rest curvature winds it past a full turn: it curls onto itself."""

    class Sim(ea.BaseSystemCollection, ea.Damping, ea.Contact, ea.CallBacks):
        pass

    sim = Sim()
    n, length = 30, 0.5
    rod = ea.CosseratRod.straight_rod(
        n,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 1.0, 0.0]),
        length,
        0.01,
        1000.0,
        youngs_modulus=2e5,
    )
    rod.rest_kappa[0, :] = 2.0 * np.pi / (0.45 * length)
    sim.append(rod)
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.05, time_step=DT)
    if contact:
        sim.detect_contact_between(rod, rod).using(ea.RodSelfContact, k=500.0, nu=0.5)
    return sim, (rod,), n_steps


def rod_on_body(ea, n_steps=2500, contact=True, friction=0.0, fixed=True, sphere=False):
    """A rod along x falls (gravity, initial speed) onto a cylinder lying along y below its
    middle, slightly off-centre so that it tips and slides."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Contact, ea.CallBacks):
        pass

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        16,
        np.array([-0.17, 0.0, 0.05]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
        0.008,
        1000.0,
        youngs_modulus=1e5,
    )
    rod.velocity_collection[2, :] = -0.5
    rod.velocity_collection[1, :] = 0.1
    sim.append(rod)
    if sphere:
        cylinder = ea.Sphere(center=np.array([0.04, 0.0, 0.0]), base_radius=0.03, density=1000.0)
    else:
        cylinder = ea.Cylinder(
            start=np.array([0.0, -0.1, 0.0]),
            direction=np.array([0.0, 1.0, 0.0]),
            normal=np.array([0.0, 0.0, 1.0]),
            base_length=0.2,
            base_radius=0.03,
            density=1000.0,
        )
    sim.append(cylinder)
    if fixed:
        sim.constrain(cylinder).using(
            ea.FixedConstraint, constrained_position_idx=(0,), constrained_director_idx=(0,)
        )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.80665]))
    if contact:
        sim.detect_contact_between(rod, cylinder).using(
            ea.RodSphereContact if sphere else ea.RodCylinderContact,
            k=5e3,
            nu=2.0,
            velocity_damping_coefficient=10.0,
            friction_coefficient=friction,
        )
    return sim, rod, cylinder, n_steps
