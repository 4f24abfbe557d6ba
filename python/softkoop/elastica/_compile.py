"""Compile a `BaseSystemCollection` description into the C++ engine (`softkoop._core.elastica`).

Order of operations follows PyElastica 1.0.0 ``finalize``: forcings and connections keep their
FIFO registration order (one ``synchronize`` group), constraints and dampers are sorted by rod
index (stable), constraints get copies of the initial data selected by their indices, then the
constraints are applied once (values, then rates).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from softkoop import _core

from . import _constraints as bc
from . import _damping as dmp
from . import _forces as frc
from . import _joints as jnt
from . import _ring_rod as ring
from ._callbacks import step_skip_of
from ._contact import (
    compile_contact,
    engine_indices,
    fixed_bodies,
    on_engine_rods,
    require_rod_targets,
)
from ._errors import unsupported
from ._forces import SlowPathWarning, overrides_python
from ._free_bodies import add_free_bodies, bind_free_bodies, compile_body_forcing
from ._held_steps import can_hide, held_class, shared_arrays
from ._rod import ARRAY_FIELDS, CosseratRod


def _snapshot(points):
    """Hashable value snapshot of an activation list/array (exact comparison, like the
    spline forcing's own change test)."""
    if isinstance(points, np.ndarray):
        return (points.dtype.str, points.shape, points.tobytes())
    try:
        return tuple(float(p) for p in points)
    except (TypeError, ValueError):
        return object()  # never equal: forces validation, which names the argument


@dataclass
class CompiledCallback:
    instance: object
    system: object
    step_skip: int  # 1 when unknown (called every step)


@dataclass
class CompiledSimulator:
    """The engine plus what the Python layer needs between C++ run segments."""

    engine: object
    rods: list
    callbacks: list = field(default_factory=list)
    actuated: list = field(default_factory=list)  # (offset, MuscleTorquesWithVaryingBetaSplines)
    hooks: list = field(default_factory=list)  # names of Python slow-path operators
    damper_dts: list = field(default_factory=list)
    dampers: list = field(default_factory=list)  # (rod index, damper descriptor), in engine order

    # Set once a constant rod array was handed out after finalize (CosseratRod.__getattr__):
    # from then on the engine checks them for writes before every run.
    watch_constants: bool = False
    # Set once rod.radius was handed out after finalize: recomputed after every run then.
    watch_radius: bool = False
    _pushed: object = None
    # gcd of the callbacks' step_skip (>= 1): a step whose index it does not divide samples
    # no callback (the step loop's cheap test before apply_callbacks).
    callback_gcd: int = 1
    # Whether the engine may hold `step` calls back (see _held_steps), and the (rod, class)
    # pairs of the rods hidden behind their held class while it does.
    holds_steps: bool = False
    _hidden: tuple = ()

    def allow_held_steps(self) -> None:
        """Let the engine hold steps back (no Python forcing; the engine itself checks for free
        bodies). Called once compilation has returned (no reference of its own left) and before
        any Python code (a callback at finalize) could keep a view."""
        if self.hooks or not all(can_hide(r) for r in self.rods):
            return
        self.holds_steps = True
        self.engine.hold_steps_while_unshared(shared_arrays(self.rods))

    def hide(self) -> None:
        """Steps are held: the rods' attribute access must run them first."""
        self._hidden = tuple((r, type(r)) for r in self.rods)
        for r, cls in self._hidden:
            object.__setattr__(r, "__class__", held_class(cls))

    def flush(self) -> None:
        """Run the held steps (if any) and show the rods again."""
        hidden, self._hidden = self._hidden, ()
        for r, cls in hidden:
            object.__setattr__(r, "__class__", cls)
        self.engine.flush()

    def before_run(self) -> None:
        """What every C++ run segment needs first: edited activations, edited constants (the
        engine runs any held steps before it takes either)."""
        self.push_inputs()
        if self.watch_constants:
            self.engine.refresh_constants()

    def after_run(self) -> None:
        """What Python may read after a C++ run segment: the current radius."""
        if self.watch_radius:
            self.engine.update_radius()

    def push_inputs(self) -> None:
        """Re-read in-place-edited activation lists (RL style) and send them to the engine
        when they changed (validated then). Called before every C++ run segment, so the
        unchanged case is kept cheap: a tuple/bytes snapshot compared by value."""
        if not self.actuated:
            return
        snapshot = tuple(_snapshot(f.points_func_array) for _, f in self.actuated)
        if snapshot == self._pushed:
            return
        u = np.zeros(self.engine.n_inputs)
        for offset, forcing in self.actuated:
            u[offset : offset + forcing.number_of_control_points] = forcing.current_targets()
        self.engine.set_inputs(u)
        self._pushed = snapshot

    def sampling_interval(self) -> int:
        """Steps until the next step that some callback samples, measured from step 0."""
        return int(np.gcd.reduce([c.step_skip for c in self.callbacks])) if self.callbacks else 0

    def apply_callbacks(self, time, current_step: int, force: bool = False) -> None:
        for cb in self.callbacks:
            if force or current_step % cb.step_skip == 0:
                cb.instance.make_callback(cb.system, time=time, current_step=current_step)

    def check_dt(self, dt: float) -> None:
        for name, t in self.damper_dts:
            if abs(t - dt) > 1e-12 * dt:
                warnings.warn(
                    f"{name} was built with time_step={t} but the simulation steps with dt={dt}; "
                    "its damping factors use time_step (as in PyElastica). Pass the actual dt.",
                    UserWarning,
                    stacklevel=4,
                )


def _unsupported(obj_cls, what: str, supported) -> NotImplementedError:
    names = ", ".join(c.__name__ for c in supported)
    return unsupported(
        f"softkoop.elastica: {what} {obj_cls.__name__} is not supported by the C++ engine "
        f"(supported: {names}); run this script with pyelastica or use a supported class"
    )


def _instantiate(proxy, *args, **kwargs):
    try:
        return proxy.cls(*args, *proxy.args, **kwargs, **proxy.kwargs)
    except TypeError as exc:
        raise TypeError(
            f"Unable to construct {proxy.feature} class {proxy.cls.__name__}: {exc}. "
            "Did you provide all necessary properties?"
        ) from None


def _add_rod(engine, rod: CosseratRod, i: int) -> None:
    """Add ``rod`` to the engine with exactly the arrays the script holds.

    The engine builds the rod from its construction-time geometry (which it validates), then
    every array of the Python description (mass, inertia, shear/bend matrices, rest lengths,
    volume, state, ...) is copied over the engine's own, so edits made before finalize act as in
    PyElastica (which copies the rod's arrays into its memory block and derives nothing).
    """
    if rod.ring_rod_flag:
        ring.add_ring_rod(engine, rod, i, ARRAY_FIELDS)
        return
    E, G, alpha_c = rod._moduli
    position0, directors0 = rod._construction
    radius0 = np.sqrt(np.asarray(rod.volume) / np.pi / np.asarray(rod.rest_lengths))
    for name in ("volume", "rest_lengths", "density"):
        a = np.asarray(getattr(rod, name))
        if not (np.all(np.isfinite(a)) and np.all(a > 0.0)):
            raise ValueError(
                f"rod {i}: {name} must be finite and > 0 in every element; "
                "restore the values set by CosseratRod.straight_rod"
            )
    engine.add_rod(
        position0,
        directors0,
        radius0,
        np.asarray(rod.density, dtype=np.float64),
        E,
        G,
        alpha_c,
        np.asarray(rod.rest_sigma, dtype=np.float64),
        np.asarray(rod.rest_kappa, dtype=np.float64),
        np.asarray(rod.shear_matrix, dtype=np.float64),
        np.asarray(rod.bend_matrix, dtype=np.float64),
        f"rod {i}",
    )
    for name in ARRAY_FIELDS:
        engine.view(i, name)[...] = getattr(rod, name)
    # Caches follow the copied constants (before dampers/joints read mass and inertia); the
    # geometry is re-evaluated from the copied state, as PyElastica's memory block does.
    engine.recompute_geometry()


def _python_forcing_hook(forcing, rod):
    """fn(time) for the C++ HookForcing: PyElastica calls apply_forces then apply_torques;
    a method left as NoForces' no-op is skipped (same result, one Python call less)."""
    cls = type(forcing)
    forces = cls.apply_forces is not frc.NoForces.apply_forces
    torques = cls.apply_torques is not frc.NoForces.apply_torques
    apply_forces, apply_torques = forcing.apply_forces, forcing.apply_torques
    float64 = np.float64

    def hook(time):
        t = float64(time)
        if forces:
            apply_forces(system=rod, time=t)
        if torques:
            apply_torques(system=rod, time=t)

    return hook


def _compile_forcing(c: CompiledSimulator, proxy, rods) -> None:
    engine = c.engine
    i = proxy.sys_idx
    proxy.require_using(f"rod {i}")
    f = _instantiate(proxy)
    cls = type(f)
    builtin = next((b for b in frc.BUILTIN_FORCINGS if isinstance(f, b)), None)
    python_path = builtin is None or overrides_python(f, builtin, ("apply_forces", "apply_torques"))
    if (
        builtin is frc.MuscleTorquesWithVaryingBetaSplines
        and not python_path
        and (callable(f.points_func_array) or f.torque_profile_recorder is not None)
    ):
        python_path = True  # time-dependent targets / profile recording live in Python
    if python_path:
        label = f"{cls.__name__} on rod {i}"
        c.hooks.append(label)
        warnings.warn(
            f"softkoop.elastica: {label} is Python code; the C++ time loop calls back into Python "
            "at every stage for it (slow path, typically 10-50x slower than a built-in forcing)",
            SlowPathWarning,
            stacklevel=4,
        )
        engine.add_hook_forcing(i, _python_forcing_hook(f, rods[i]), cls.__name__)
        return
    if builtin is frc.GravityForces:
        engine.add_gravity(i, f.acc_gravity)
    elif builtin is frc.UniformForces:
        engine.add_uniform_forces(i, f.force)
    elif builtin is frc.UniformTorques:
        engine.add_uniform_torques(i, f.torque)
    elif builtin is frc.EndpointForces:
        engine.add_endpoint_forces(i, f.start_force, f.end_force, f.ramp_up_time)
    elif builtin is frc.MuscleTorques:
        n = rods[i].n_elems
        if f.s.shape != (n,):
            raise ValueError(
                f"MuscleTorques on rod {i}: rest_lengths has {f.s.size} entries but "
                f"the rod has {n} elements"
            )
        # The period as given: the engine's 2π/period is then PyElastica's angular frequency
        # bit for bit (0 for period = inf, a static profile).
        engine.add_muscle_torques(
            i, f.my_spline, f.s, f.period, f.wave_number, f.phase_shift, f.direction, f.ramp_up_time
        )
    elif builtin is frc.EndpointForcesSinusoidal:
        engine.add_endpoint_forces_sinusoidal(
            i,
            f.start_force_mag,
            f.end_force_mag,
            f.ramp_up_time,
            f.normal_direction,
            f.roll_direction,
        )
    elif builtin is frc.SlenderBodyTheory:
        engine.add_slender_body_theory(i, f.dynamic_viscosity)
    elif builtin is frc.MuscleTorquesWithVaryingBetaSplines:
        offset = engine.add_spline_muscle_torques(
            i,
            f.number_of_control_points,
            f.base_length,
            f.muscle_torque_scale,
            f.direction,
            f.max_rate,
        )
        c.actuated.append((offset, f))


def _compile_connection(engine, proxy, rods) -> None:
    i1, i2 = proxy.sys_idx
    proxy.require_using(f"rods {i1} and {i2}")
    j = _instantiate(proxy)
    builtin = next(
        (b for b in (jnt.FixedJoint, jnt.HingeJoint, jnt.FreeJoint) if type(j) is b), None
    )
    if builtin is None:
        base = next((b for b in jnt.BUILTIN_JOINTS if isinstance(j, b)), None)
        if base is not None and not overrides_python(j, base, ("apply_forces", "apply_torques")):
            builtin = base
    if builtin is None:
        raise _unsupported(type(j), "connection", jnt.BUILTIN_JOINTS)
    for a, b in zip(proxy.first_idx, proxy.second_idx):
        if builtin is jnt.FreeJoint:
            engine.add_joint("FreeJoint", i1, a, i2, b, j.k, j.nu, 0.0, 0.0, np.zeros(3))
        elif builtin is jnt.HingeJoint:
            engine.add_joint("HingeJoint", i1, a, i2, b, j.k, j.nu, j.kt, 0.0, j.normal_direction)
        else:
            engine.add_joint(
                "FixedJoint", i1, a, i2, b, j.k, j.nu, j.kt, j.nut, j.rest_rotation_matrix
            )


def _compile_constraint(engine, proxy, rods) -> None:
    i = proxy.sys_idx
    proxy.require_using(f"rod {i}")
    rod = rods[i]
    if proxy.cls not in bc.BUILTIN_CONSTRAINTS:
        raise _unsupported(proxy.cls, "boundary condition", bc.BUILTIN_CONSTRAINTS)
    pos_idx, dir_idx = proxy.constrained_position_idx, proxy.constrained_director_idx
    for idx, n, name in (
        (pos_idx, rod.n_nodes, "constrained_position_idx"),
        (dir_idx, rod.n_elems, "constrained_director_idx"),
    ):
        for k in idx:
            if not -n <= int(k) < n:
                raise IndexError(
                    f"{proxy.cls.__name__} on rod {i}: {name} entry {k} is out of "
                    f"range for {n} entries"
                )
    positions = [rod.position_collection[..., k].copy() for k in pos_idx]
    directors = [rod.director_collection[..., k].copy() for k in dir_idx]
    inst = _instantiate(
        proxy,
        *positions,
        *directors,
        _system=rod,
        constrained_position_idx=pos_idx,
        constrained_director_idx=dir_idx,
    )
    if type(inst) is bc.FreeBC:
        return
    if rod.ring_rod_flag:  # the padded engine rod: other indices, OneEndFixedBC as fixed node 0
        pos_idx, dir_idx = ring.constraint_indices(inst, pos_idx, dir_idx, rod.n_elems, i)
        if type(inst) is bc.OneEndFixedBC:
            inst = bc.FixedConstraint(
                constrained_position_idx=pos_idx, constrained_director_idx=dir_idx
            )
    if type(inst) is bc.OneEndFixedBC:
        engine.add_one_end_fixed(
            i, inst.fixed_position_collection, np.ascontiguousarray(inst.fixed_directors_collection)
        )
    elif type(inst) is bc.FixedConstraint:
        engine.add_general_constraint(i, list(pos_idx), list(dir_idx), [True] * 3, [True] * 3, True)
    elif type(inst) is bc.HelicalBucklingBC:
        engine.add_helical_buckling_bc(
            i,
            inst.twisting_time,
            inst.final_start_position,
            inst.final_end_position,
            np.ascontiguousarray(inst.final_start_directors),
            np.ascontiguousarray(inst.final_end_directors),
            inst.shrink_vel,
            inst.ang_vel,
        )
    elif type(inst) is bc.GeneralConstraint:
        engine.add_general_constraint(
            i,
            list(pos_idx),
            list(dir_idx),
            [bool(x) for x in inst.translational_constraint_selector],
            [bool(x) for x in inst.rotational_constraint_selector],
            False,
        )


def _compile_damper(c: CompiledSimulator, proxy, rods) -> None:
    i = proxy.sys_idx
    proxy.require_using(f"rod {i}")
    if proxy.cls is dmp.LaplaceDissipationFilter:
        d = _instantiate(proxy, _system=rods[i])
        c.engine.add_laplace_filter(i, d.filter_order)
        c.dampers.append((i, d))
        return
    if proxy.cls is not dmp.AnalyticalLinearDamper:
        raise _unsupported(proxy.cls, "damper", dmp.BUILTIN_DAMPERS)
    d = _instantiate(proxy, _system=rods[i])
    k = d.constants
    if d.protocol == "damping_constant":
        g1, g2 = k["damping_constant"], 0.0
    elif d.protocol == "uniform":
        g1, g2 = k["uniform_damping_constant"], 0.0
    else:
        g1, g2 = k["translational_damping_constant"], k["rotational_damping_constant"]
    c.engine.add_analytical_damper(i, d.protocol, g1, g2, d.time_step)
    c.dampers.append((i, d))
    c.damper_dts.append((f"AnalyticalLinearDamper on rod {i}", d.time_step))


def compile_simulator(sim, *, damp_at_finalize: bool = False) -> CompiledSimulator:
    """Build the engine for ``sim`` (a finalized-to-be `BaseSystemCollection`).

    ``damp_at_finalize``: run the dampers once after the constraints, as PyElastica 1.0.0's
    finalize does when Constraints precedes Damping in the class bases (the collection decides).
    """
    systems = list(sim.systems())
    rods = [s for s in systems if isinstance(s, CosseratRod)]
    index = engine_indices(systems)  # system index -> engine rod index
    require_rod_targets(sim, systems)
    fixed = fixed_bodies(sim, systems)
    if not rods:
        raise ValueError(f"{type(sim).__name__}.finalize: no rods were appended")
    engine = _core.elastica.Engine()
    c = CompiledSimulator(engine=engine, rods=rods)
    for i, rod in enumerate(rods):
        _add_rod(engine, rod, i)
    bodies = add_free_bodies(engine, systems, fixed)  # system index -> engine body index
    ring.check_ring_operators(sim, systems)
    n = len(systems)
    for kind, proxy in sim._synchronize:
        if kind == "forcing" and int(proxy.sys_idx) % n not in index:
            compile_body_forcing(engine, proxy, int(proxy.sys_idx) % n, bodies, systems)
        elif kind == "forcing":
            _compile_forcing(c, on_engine_rods(proxy, index, n), rods)
        elif kind == "contact":
            compile_contact(c, proxy, systems, bodies, index)
        else:
            _compile_connection(engine, on_engine_rods(proxy, index, n), rods)
    on_rods = [
        on_engine_rods(p, index, n) for p in sim._constraint_list if int(p.sys_idx) % n in index
    ]
    for proxy in sorted(on_rods, key=lambda p: p.sys_idx):
        _compile_constraint(engine, proxy, rods)
    dampers = [on_engine_rods(p, index, n) for p in sim._damper_list]
    for proxy in sorted(dampers, key=lambda p: p.sys_idx):
        _compile_damper(c, proxy, rods)
    for i, rod in enumerate(rods):
        if rod.ring_rod_flag:  # after every other constraint and damper, as in PyElastica
            engine.add_ring_boundary(i)

    # Every array went into the engine with its rod (_add_rod); from now on the rod shows the
    # engine's views.
    for i, rod in enumerate(rods):
        views = (
            ring.ring_views(engine, i, rod.n_elems, ARRAY_FIELDS)
            if rod.ring_rod_flag
            else {name: engine.view(i, name) for name in ARRAY_FIELDS}
        )
        rod._bind_engine(views, c)
        rod._engine = (engine, i)
    bind_free_bodies(engine, systems, bodies)
    c.push_inputs()
    engine.finalize()
    if damp_at_finalize:
        for i, d in c.dampers:
            r = rods[i]
            d.dampen_rates(
                SimpleNamespace(
                    mass=r._array("mass"),
                    ring_rod_flag=r.ring_rod_flag,
                    dilatation=r.dilatation,
                    inv_mass_second_moment_of_inertia=r._array("inv_mass_second_moment_of_inertia"),
                    velocity_collection=r.velocity_collection,
                    omega_collection=r.omega_collection,
                )
            )

    for proxy in sim._callback_list:
        proxy.require_using(f"system {proxy.sys_idx}")
        inst = _instantiate(proxy)
        idx = proxy.sys_idx
        if isinstance(idx, dict):
            system = {k: systems[v] for k, v in idx.items()}
        elif isinstance(idx, (list, tuple)):
            system = type(idx)(systems[v] for v in idx)
        else:
            system = systems[idx]
        skip = step_skip_of(inst, proxy.kwargs)
        if skip is None:
            warnings.warn(
                f"softkoop.elastica: callback {type(inst).__name__} has no step_skip; it is "
                "called at every step, which makes the C++ loop return to Python every step. "
                "Pass step_skip=... to using() or set self.step_skip.",
                SlowPathWarning,
                stacklevel=4,
            )
            skip = 1
        c.callbacks.append(CompiledCallback(inst, system, skip))
    c.callback_gcd = max(c.sampling_interval(), 1)
    return c
