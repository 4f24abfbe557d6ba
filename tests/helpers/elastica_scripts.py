"""PyElastica-style scripts run unchanged under `elastica` (pyelastica 1.0.0) and
`softkoop.elastica`: each takes the module as `ea` and returns the recorded callback data.

Kept small (n_e 10–20, 1000–2000 steps) so that the reference runs stay within the CI budget.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from softkoop.elastica import MuscleTorquesWithVaryingBetaSplines as _SplineMuscles


def _spline_muscles(ea):
    """The RL spline muscle class: softkoop's own (compiled) or, under pyelastica, the same
    Python implementation registered as an ``elastica.NoForces`` (the reference)."""
    if hasattr(ea, "MuscleTorquesWithVaryingBetaSplines"):
        return ea.MuscleTorquesWithVaryingBetaSplines
    return type("MuscleTorquesWithVaryingBetaSplines", (_SplineMuscles, ea.NoForces), {})


def _relative_rotation(ea):
    if hasattr(ea, "get_relative_rotation_two_systems"):
        return ea.get_relative_rotation_two_systems
    from elastica._rotations import get_relative_rotation_two_systems  # pyelastica 1.0.0

    return get_relative_rotation_two_systems


def _recorder(ea, every):
    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip, store):
            super().__init__()
            self.every = step_skip
            self.store = store

        def make_callback(self, system, time, current_step):
            if current_step % self.every == 0:
                self.store["time"].append(float(time))
                self.store["step"].append(current_step)
                self.store["position"].append(system.position_collection.copy())
                self.store["velocity"].append(system.velocity_collection.copy())
                self.store["directors"].append(system.director_collection.copy())
                self.store["omega"].append(system.omega_collection.copy())
                self.store["lengths"].append(system.lengths.copy())

    return Record


def small_rod(ea, n_elem=4, youngs_modulus=1e6, **kw):
    """``ea.CosseratRod.straight_rod`` along z from the origin, normal x, 1 m long, radius
    0.05 m, 1000 kg/m³; ``kw`` as straight_rod's."""
    return ea.CosseratRod.straight_rod(
        n_elem,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        1.0,
        0.05,
        1000.0,
        youngs_modulus=youngs_modulus,
        **kw,
    )


def _arm(ea, n_elem=10, **kw):
    return small_rod(ea, n_elem, youngs_modulus=1e7, **kw)


def _finish(store):
    return {k: np.asarray(v) for k, v in store.items()}


def clamped_muscle_arm(ea, final_time=0.2, n_steps=2000):
    """Clamped arm driven by PyElastica MuscleTorques (with spline), callback every 100 steps."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.CallBacks):
        pass

    sim = Sim()
    rod = _arm(ea, 10, shear_modulus=1e7 / 3)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(
        ea.MuscleTorques,
        base_length=1.0,
        b_coeff=np.array([0.0, 3.0, 5.0, 4.0, 0.0]),
        period=0.5,
        wave_number=2.0 * np.pi,
        phase_shift=0.3,
        direction=np.array([0.0, 1.0, 0.0]),
        rest_lengths=rod.rest_lengths,
        ramp_up_time=0.05,
        with_spline=True,
    )
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(_recorder(ea, 100), step_skip=100, store=store)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, final_time, n_steps, progress_bar=False)
    sim.close()
    return _finish(store)


def gravity_damped_arm(ea, protocol="damping_constant", final_time=0.2, n_steps=2000):
    """Arm under gravity, analytical damper (chosen protocol), spline muscle torques (RL),
    endpoint and uniform forces."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks):
        pass

    dt = final_time / n_steps
    sim = Sim()
    rod = _arm(ea, 12)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.81, -9.81]))
    sim.add_forcing_to(rod).using(
        _spline_muscles(ea),
        base_length=1.0,
        number_of_control_points=4,
        points_func_array=[0.5, -0.3, 0.8, 0.2],
        muscle_torque_scale=20.0,
        direction="normal",
        step_skip=100,
        max_rate_of_change_of_activation=np.inf,
    )
    sim.add_forcing_to(rod).using(
        _spline_muscles(ea),
        base_length=1.0,
        number_of_control_points=3,
        points_func_array=np.array([-0.4, 0.6, 0.1]),
        muscle_torque_scale=15.0,
        direction="binormal",
        max_rate_of_change_of_activation=0.05,
    )
    sim.add_forcing_to(rod).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([0.0, 2.0, 0.0]),
        ramp_up_time=0.05,
    )
    sim.add_forcing_to(rod).using(
        ea.UniformTorques, torque=0.5, direction=np.array([0.0, 0.0, 1.0])
    )
    sim.add_forcing_to(rod).using(ea.UniformForces, force=1.0, direction=np.array([1.0, 0.0, 0.0]))
    kw = {
        "damping_constant": {"damping_constant": 1.2732},
        "uniform": {"uniform_damping_constant": 2.0},
        "physical": {"translational_damping_constant": 5.0, "rotational_damping_constant": 0.01},
    }[protocol]
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, time_step=dt, **kw)
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(_recorder(ea, 200), step_skip=200, store=store)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, final_time, n_steps, progress_bar=False)
    return _finish(store)


def joined_rods(ea, joint="FixedJoint", final_time=0.1, n_steps=1000):
    """Two rods forming an L corner, joined end to start; the first is clamped."""

    class Sim(
        ea.BaseSystemCollection,
        ea.Constraints,
        ea.Forcing,
        ea.Connections,
        ea.Damping,
        ea.CallBacks,
    ):
        pass

    dt = final_time / n_steps
    sim = Sim()
    r1 = ea.CosseratRod.straight_rod(
        10,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        0.5,
        0.02,
        1000.0,
        youngs_modulus=1e6,
    )
    r2 = ea.CosseratRod.straight_rod(
        10,
        np.array([0.0, 0.0, 0.5]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.5,
        0.02,
        1000.0,
        youngs_modulus=1e6,
    )
    sim.append(r1)
    sim.append(r2)
    sim.constrain(r1).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    if joint == "FreeJoint":
        sim.connect(r1, r2, first_connect_idx=-1, second_connect_idx=0).using(
            ea.FreeJoint, k=1e4, nu=1.0
        )
    elif joint == "HingeJoint":
        sim.connect(r1, r2, first_connect_idx=-1, second_connect_idx=0).using(
            ea.HingeJoint, k=1e4, nu=1.0, kt=5.0, normal_direction=np.array([0.0, 1.0, 0.0])
        )
    else:
        R = _relative_rotation(ea)(r1, -1, r2, 0)
        sim.connect(r1, r2, first_connect_idx=-1, second_connect_idx=0).using(
            ea.FixedJoint, k=1e4, nu=1.0, kt=5.0, nut=0.01, rest_rotation_matrix=R
        )
    sim.add_forcing_to(r2).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.81, 0.0]))
    sim.dampen(r2).using(ea.AnalyticalLinearDamper, uniform_damping_constant=1.0, time_step=dt)
    s1, s2 = defaultdict(list), defaultdict(list)
    sim.collect_diagnostics(r1).using(_recorder(ea, 100), step_skip=100, store=s1)
    sim.collect_diagnostics(r2).using(_recorder(ea, 100), step_skip=100, store=s2)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, final_time, n_steps, progress_bar=False)
    a, b = _finish(s1), _finish(s2)
    return {**{f"rod1_{k}": v for k, v in a.items()}, **{f"rod2_{k}": v for k, v in b.items()}}


def user_python_forcing(ea, final_time=0.05, n_steps=500):
    """A user NoForces subclass (time-dependent lateral tip force and a twisting couple),
    stepped with the explicit `do_step` loop of the RL examples."""

    class TipWiggle(ea.NoForces):
        def __init__(self, amplitude, frequency):
            super().__init__()
            self.amplitude = amplitude
            self.frequency = frequency

        def apply_forces(self, system, time=0.0):
            system.external_forces[0, -1] += self.amplitude * np.sin(
                2 * np.pi * self.frequency * time
            )

        def apply_torques(self, system, time=0.0):
            system.external_torques[2, :] += 0.01 * system.velocity_collection[0, 1:]

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.CallBacks):
        pass

    sim = Sim()
    rod = _arm(ea, 10)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.FixedConstraint, constrained_position_idx=(0, 1), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(TipWiggle, amplitude=50.0, frequency=20.0)
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(_recorder(ea, 50), step_skip=50, store=store)
    sim.finalize()
    stepper = ea.PositionVerlet()
    do_step, stages = ea.extend_stepper_interface(stepper, sim)
    dt = final_time / n_steps
    t = np.float64(0.0)
    for _ in range(n_steps):
        t = stepper.step(sim, t, dt)
    return _finish(store)


def general_constraint_pefrl(ea, final_time=0.05, n_steps=500):
    """GeneralConstraint at the base (translations fixed, one rotation free), PEFRL stepper."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.CallBacks):
        pass

    sim = Sim()
    rod = _arm(ea, 10)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.GeneralConstraint,
        constrained_position_idx=(0,),
        constrained_director_idx=(0,),
        translational_constraint_selector=np.array([True, True, True]),
        rotational_constraint_selector=np.array([True, True, False]),
    )
    sim.add_forcing_to(rod).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([5.0, 3.0, 0.0]),
        ramp_up_time=0.01,
    )
    sim.add_forcing_to(rod).using(
        ea.UniformTorques, torque=2.0, direction=np.array([0.0, 0.0, 1.0])
    )
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(_recorder(ea, 50), step_skip=50, store=store)
    sim.finalize()
    ea.integrate(ea.PEFRL(), sim, final_time, n_steps, progress_bar=False)
    return _finish(store)


SCRIPTS = {
    "clamped_muscle_arm": clamped_muscle_arm,
    "gravity_damped_arm": gravity_damped_arm,
    "gravity_damped_arm_uniform": lambda ea: gravity_damped_arm(ea, "uniform"),
    "gravity_damped_arm_physical": lambda ea: gravity_damped_arm(ea, "physical"),
    "joined_free": lambda ea: joined_rods(ea, "FreeJoint"),
    "joined_hinge": lambda ea: joined_rods(ea, "HingeJoint"),
    "joined_fixed": lambda ea: joined_rods(ea, "FixedJoint"),
    "user_python_forcing": user_python_forcing,
    "general_constraint_pefrl": general_constraint_pefrl,
}


def rl_action_changes(ea, n_steps=300, dt=1e-4):
    """Elastica-RL usage: `do_step` loop, the activation list edited in place between
    episodes of steps (the compiled spline forcing must see every change)."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks):
        pass

    sim = Sim()
    rod = _arm(ea, 10)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    action = [0.0, 0.0, 0.0, 0.0]
    sim.add_forcing_to(rod).using(
        _spline_muscles(ea),
        base_length=1.0,
        number_of_control_points=4,
        points_func_array=action,
        muscle_torque_scale=30.0,
        direction="binormal",
        max_rate_of_change_of_activation=np.inf,
    )
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=1.2732, time_step=dt)
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(_recorder(ea, 100), step_skip=100, store=store)
    sim.finalize()
    stepper = ea.PositionVerlet()
    do_step, stages = ea.extend_stepper_interface(stepper, sim)
    t = np.float64(0.0)
    for new in ([0.5, -0.5, 1.0, 0.2], [-1.0, 0.3, 0.0, 0.7], [0.1, 0.1, -0.2, 0.0]):
        action[:] = new
        for _ in range(n_steps):
            t = stepper.step(sim, t, dt)
    return _finish(store)


SCRIPTS["rl_action_changes"] = rl_action_changes


def tapered_precurved_beam(ea, final_time=0.05, n_steps=1000):
    """Tapered rod (per-element radius and density) with rest curvature, pinned at both ends
    by FixedConstraint (positions only at the far end), PyElastica's MyCallBack."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks):
        pass

    n = 12
    sim = Sim()
    rest_kappa = np.zeros((3, n - 1))
    rest_kappa[0] = 2.0
    rod = ea.CosseratRod.straight_rod(
        n,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.6,
        np.linspace(0.02, 0.01, n),
        np.linspace(1200.0, 800.0, n),
        youngs_modulus=5e6,
        shear_modulus=2e6,
        rest_kappa=rest_kappa,
    )
    sim.append(rod)
    sim.constrain(rod).using(
        ea.FixedConstraint, constrained_position_idx=(0, -1), constrained_director_idx=(0,)
    )
    sim.dampen(rod).using(
        ea.AnalyticalLinearDamper,
        translational_damping_constant=0.5,
        rotational_damping_constant=1e-4,
        time_step=final_time / n_steps,
    )
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(ea.MyCallBack, step_skip=100, callback_params=store)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, final_time, n_steps, progress_bar=False)
    return _finish(store)


def chain_of_three(ea, final_time=0.05, n_steps=500):
    """Three collinear rods, FreeJoint with a list of indices and a dict-of-systems callback."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Connections, ea.CallBacks):
        pass

    sim = Sim()
    rods = [
        ea.CosseratRod.straight_rod(
            8,
            np.array([0.0, 0.0, 0.4 * i]),
            np.array([0.0, 0.0, 1.0]),
            np.array([1.0, 0.0, 0.0]),
            0.4,
            0.02,
            1000.0,
            youngs_modulus=1e6,
        )
        for i in range(3)
    ]
    for r in rods:
        sim.append(r)
    sim.constrain(rods[0]).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.connect(rods[0], rods[1], first_connect_idx=[-1], second_connect_idx=[0]).using(
        ea.FreeJoint, k=5e3, nu=0.5
    )
    sim.connect(rods[1], rods[2], first_connect_idx=-1, second_connect_idx=0).using(
        ea.FixedJoint, k=5e3, nu=0.5, kt=2.0
    )
    sim.add_forcing_to(rods[2]).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([0.5, 0.2, 0.0]),
        ramp_up_time=0.01,
    )

    class DictRecord(ea.CallBackBaseClass):
        def __init__(self, step_skip, store):
            self.step_skip, self.store = step_skip, store

        def make_callback(self, system, time, current_step):
            if current_step % self.step_skip == 0:
                for key, r in system.items():
                    self.store[f"{key}_position"].append(r.position_collection.copy())

    store = defaultdict(list)
    sim.collect_diagnostics({"a": rods[0], "b": rods[1], "c": rods[2]}).using(
        DictRecord, step_skip=50, store=store
    )
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, final_time, n_steps, progress_bar=False)
    return _finish(store)


SCRIPTS["tapered_precurved_beam"] = tapered_precurved_beam
SCRIPTS["chain_of_three"] = chain_of_three


def simulator_class(ea, *mixins: str):
    """``class Sim(ea.BaseSystemCollection, ea.<mixin>, ...)``, the mixins named in the order
    given (the order matters: PyElastica's finalize runs the dampers when Constraints comes
    before Damping)."""
    return type("Sim", (ea.BaseSystemCollection, *(getattr(ea, m) for m in mixins)), {})


def integrate_recorded(ea, sim, rod, n_steps: int, dt: float, every: int = 100) -> dict:
    """Record ``rod`` every ``every`` steps (`elastica_comparison.recorder`), finalize ``sim``
    and integrate ``n_steps`` of ``dt`` [s] with PositionVerlet; the recorded dict of lists."""
    from helpers.elastica_comparison import recorder

    store = {}
    sim.collect_diagnostics(rod).using(recorder(ea, every), step_skip=every, store=store)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, n_steps * dt, n_steps, progress_bar=False)
    return store


def sagging_rod(ea, store, n_elem=13, step_skip=7, dt=1e-4, forcing=None):
    """A soft rod held at both ends, gravity and damping for time step ``dt`` [s], finalized;
    a callback every ``step_skip`` steps (None: no callback) appends (step, time, positions,
    radius, internal forces) to ``store``; ``forcing``: (class, *args) of an extra forcing.
    Returns (simulator, rod)."""
    Sim = simulator_class(ea, "Constraints", "Forcing", "Damping", "CallBacks")

    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip):
            super().__init__()
            self.every = step_skip

        def make_callback(self, system, time, current_step):
            if current_step % self.every == 0:
                store.append(
                    (
                        current_step,
                        float(time),
                        system.position_collection.copy(),
                        system.radius.copy(),
                        system.internal_forces.copy(),
                    )
                )

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        n_elem,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        1.0,
        0.01,
        636.6,
        youngs_modulus=1e4,
        shear_modulus=1e4 / 1.5,
    )
    sim.append(rod)
    sim.constrain(rod).using(
        ea.FixedConstraint, constrained_position_idx=(0, -1), constrained_director_idx=(0, -1)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    if forcing is not None:
        cls, *args = forcing
        sim.add_forcing_to(rod).using(cls, *args)
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.3, time_step=dt)
    if step_skip is not None:
        sim.collect_diagnostics(rod).using(Record, step_skip=step_skip)
    sim.finalize()
    return sim, rod
