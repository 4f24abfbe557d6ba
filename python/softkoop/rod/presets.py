"""The rod robots of the thesis (docs/theory/rod.md §10).

* :func:`soft_arm` — the clamped soft arm with two spline muscle-torque forcings.
* :func:`cantilever` — the steel cantilever under gravity (beam-theory validation case).
* :func:`grid` — an m×m grid of arm rods joined at the junctions, clamped at the bottom edge.

All parameters are overridable (``soft_arm(n_elements=40, torque_scale=50)``) and end up in
``model.config``.
"""

from __future__ import annotations

import math

import numpy as np

from softkoop._core import rod as _core
from softkoop._validation import positive_float, positive_int
from softkoop.rod.model import RodModel, register_builder

__all__ = ["soft_arm", "cantilever", "grid", "arm_tracking_nodes"]

_DIRECTIONS = {"normal": 0, "binormal": 1, "tangent": 2}


def arm_tracking_nodes(n_elements: int, n_tracking: int = 6) -> list[int]:
    """Nodes round(i·n_e/(n_tracking−1)), i = 0..n_tracking−1 (base included, docs/theory/rod.md §10)."""
    n_tracking = positive_int(n_tracking, "n_tracking", minimum=2)
    return [int(round(i * n_elements / (n_tracking - 1))) for i in range(n_tracking)]


def _moduli(cfg: dict) -> tuple[float, float, float]:
    E = positive_float(cfg["youngs_modulus"], "youngs_modulus")
    G = cfg.get("shear_modulus")
    G = E / 3.0 if G is None else positive_float(G, "shear_modulus")
    alpha_c = positive_float(cfg.get("alpha_c", 27.0 / 28.0), "alpha_c")
    return E, G, alpha_c


def _add_damping(system, rod: int, cfg: dict) -> None:
    """Attach the configured damping: an AnalyticalLinearDamper protocol or legacy ν (rod.md §4.2)."""
    kind = cfg.get("damping", "damping_constant")
    dt = cfg["dt"]
    if kind in (None, "none"):
        return
    if kind == "damping_constant":
        system.add_damper(
            rod,
            "damping_constant",
            dt,
            positive_float(cfg["damping_constant"], "damping_constant", allow_zero=True),
        )
    elif kind == "uniform":
        system.add_damper(
            rod,
            "uniform",
            dt,
            positive_float(cfg["damping_constant"], "damping_constant", allow_zero=True),
        )
    elif kind == "physical":
        system.add_damper(
            rod,
            "physical",
            dt,
            positive_float(
                cfg["translational_damping_constant"],
                "translational_damping_constant",
                allow_zero=True,
            ),
            positive_float(
                cfg["rotational_damping_constant"], "rotational_damping_constant", allow_zero=True
            ),
        )
    elif kind == "legacy":
        system.set_legacy_damping(
            rod, positive_float(cfg["legacy_nu"], "legacy_nu", allow_zero=True)
        )
    else:
        raise ValueError(
            f"damping: expected 'damping_constant', 'uniform', 'physical', 'legacy' or 'none', got {kind!r}"
        )


def _vec(x, name) -> np.ndarray:
    v = np.asarray(x, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {x!r}")
    return v


# ---------------------------------------------------------------------------------- soft arm
_ARM_DEFAULTS = dict(
    n_elements=20,
    length=1.0,
    radius=0.05,
    density=1000.0,
    youngs_modulus=1e7,
    shear_modulus=None,  # None -> E/3 (Poisson ratio 0.5)
    alpha_c=27.0 / 28.0,
    start=[0.0, 0.0, 0.0],
    direction=[0.0, 0.0, 1.0],
    normal=[1.0, 0.0, 0.0],
    dt=1e-4,
    sample_dt=0.01,
    damping="damping_constant",
    damping_constant=10.0 / (1000.0 * math.pi * 0.05**2),  # ν/(ρA), thesis ν = 10 (rod.md §4.2)
    translational_damping_constant=0.0,
    rotational_damping_constant=0.0,
    legacy_nu=10.0,
    muscle_directions=["normal", "binormal"],
    n_control_points=5,
    torque_scale=80.0,  # calibrated by shooting (benchmarks/results/e2e.md, 'Actuation calibration')
    max_rate_of_change=None,  # None: inputs jump (max_rate = inf)
    # "material": the spline profile on the rest arclength, a fixed linear map of u (smooth
    # plant, docs/identification.md "Actuation profile"); "current": Elastica-RL's re-evaluation
    # at the current arclength whenever an input changes (the PyElastica parity tests use it).
    muscle_profile="material",
    gravity=False,
    acc_gravity=[0.0, 0.0, -9.81],
    n_tracking=6,
    stepper="PositionVerlet",
    allow_unstable_dt=False,
    input_range=[-1.0, 1.0],
)


def _with_overrides(defaults: dict, overrides: dict, preset: str) -> dict:
    """Defaults updated with overrides; an unknown key fails naming it and the known ones."""
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        raise ValueError(f"{preset}: unknown parameter(s) {unknown}; known: {sorted(defaults)}")
    cfg = dict(defaults)
    cfg.update(overrides)
    return cfg


def _clamped_straight_rod(cfg: dict, name: str):
    """A one-rod system from cfg, clamped at its base (OneEndFixedBC); returns (system, n_e, L)."""
    n = positive_int(cfg["n_elements"], "n_elements", minimum=2)
    L = positive_float(cfg["length"], "length")
    E, G, alpha_c = _moduli(cfg)
    s = _core.RodSystem()
    s.add_straight_rod(
        n,
        _vec(cfg["start"], "start"),
        _vec(cfg["direction"], "direction"),
        _vec(cfg["normal"], "normal"),
        L,
        cfg["radius"],
        cfg["density"],
        youngs_modulus=E,
        shear_modulus=G,
        alpha_c=alpha_c,
        name=name,
    )
    s.add_one_end_fixed(0)
    return s, n, L


def soft_arm(**overrides) -> RodModel:
    """The thesis soft arm (docs/theory/rod.md §10): a clamped rod actuated by spline muscle torques.

    Defaults: n_e = 20, L = 1 m, r = 0.05 m, ρ = 1000 kg/m³, E = 1e7 Pa, G = E/3,
    α_c = 27/28, along +z from the origin (d1 = e_x), clamped at the base (OneEndFixedBC),
    dt = 1e-4 s, sampled every 0.01 s (100 steps), AnalyticalLinearDamper
    ``damping_constant = ν/(ρA) = 1.2732 s⁻¹``, gravity off.

    Inputs (10): u[0:5] are the control values of the normal (d1) spline muscle, u[5:10]
    those of the binormal (d2) one, each in [−1, 1] and multiplied by ``torque_scale``
    [N·m per element]. The default torque_scale = 80 is chosen so that |u| ≤ 1 reaches the
    tasks of docs/theory/control.md §4: the tip set point [0.1, 0.2, 0.3] (by a bend in the
    vertical plane through it) and the C, S and inverted-U letter shapes of
    :mod:`softkoop.shapes` (how close: benchmarks/RESULTS.md). At this scale |u| = 1 on one
    muscle curls the arm by more than a full turn. The tip and U equilibria are open-loop
    unstable (the arm whirls out of plane): they need feedback.

    Outputs (18): positions of the 6 tracking nodes round(i·n_e/5), i = 0..5 (base included).

    Any entry of ``model.config`` can be overridden, e.g. ``soft_arm(n_elements=40)``,
    ``soft_arm(gravity=True)``, ``soft_arm(damping="legacy", legacy_nu=10)``.

    ``muscle_profile`` says where the spline torque profile is evaluated: "material" (default)
    on the rest arclength, so the torque is a fixed linear map of u as in PyElastica's core
    MuscleTorques; "current" on the current arclength whenever an input changes, as
    Elastica-RL does (the torque then depends on the stretch at that instant).
    """
    cfg = _with_overrides(_ARM_DEFAULTS, overrides, "soft_arm")
    return RodModel("arm", cfg)


@register_builder("arm")
def _build_arm(cfg: dict):
    s, n, L = _clamped_straight_rod(cfg, "arm")
    if cfg["gravity"]:
        s.add_gravity(0, _vec(cfg["acc_gravity"], "acc_gravity"))
    rate = cfg.get("max_rate_of_change")
    rate = math.inf if rate is None else positive_float(rate, "max_rate_of_change")
    ncp = positive_int(cfg["n_control_points"], "n_control_points", minimum=2)
    scale = float(cfg["torque_scale"])
    if not math.isfinite(scale):
        raise ValueError("torque_scale: must be finite")
    profile = cfg.get("muscle_profile", "current")
    if profile not in ("material", "current"):
        raise ValueError(
            f"muscle_profile: expected 'material' (rest arclength) or 'current' "
            f"(current arclength), got {profile!r}"
        )
    for d in cfg["muscle_directions"]:
        if d not in _DIRECTIONS:
            raise ValueError(f"muscle_directions: {d!r} is not one of {list(_DIRECTIONS)}")
        s.add_spline_muscle_torques(0, ncp, L, scale, _DIRECTIONS[d], rate, profile)
    tip_force = cfg.get("tip_force")  # optional lab-frame point force at the tip [N], constant
    if tip_force is not None:  # (a disturbance for robustness tests; not a default config key)
        s.add_endpoint_forces(
            0, np.zeros(3), np.asarray(_vec(tip_force, "tip_force"), dtype=float), 1e-12
        )
    _add_damping(s, 0, cfg)
    s.finalize()
    nodes = arm_tracking_nodes(n, cfg["n_tracking"])
    return s, [(0, i) for i in nodes], {"length": L}


# ---------------------------------------------------------------------------------- cantilever
_CANTILEVER_DEFAULTS = dict(
    n_elements=20,
    length=0.4,
    radius=0.0012,
    density=8000.0,
    youngs_modulus=207e9,
    shear_modulus=None,
    alpha_c=27.0 / 28.0,
    start=[0.0, 0.0, 0.0],
    direction=[1.0, 0.0, 0.0],
    normal=[0.0, 0.0, 1.0],
    acc_gravity=[0.0, 0.0, -9.81],  # across the beam, in the d1–d3 plane: planar motion
    dt=4e-7,
    sample_dt=1e-3,
    damping="none",
    damping_constant=0.0,
    translational_damping_constant=0.0,
    rotational_damping_constant=0.0,
    legacy_nu=0.0,
    n_tracking=6,
    stepper="PositionVerlet",
    allow_unstable_dt=False,
    input_range=[-1.0, 1.0],
)


def cantilever(**overrides) -> RodModel:
    """The steel cantilever of docs/theory/rod.md §10 (validation against beam theory).

    L = 0.4 m, r = 1.2 mm, E = 207 GPa, ρ = 8000 kg/m³, clamped at x = 0, gravity 9.81 m/s²
    along −z (across the beam, planar motion), undamped by default, dt = 4e-7 s (the rod.md §9
    estimate is 4.1e-7 s at n_e = 20), sampled every 1 ms. Beam theory: first frequency
    10.67 Hz, static tip sag qL⁴/(8EI) = 3.370 mm. No control inputs (n_inputs = 0: pass
    U of shape (T, 0)). Outputs: 6 tracking nodes as for the arm.
    """
    cfg = _with_overrides(_CANTILEVER_DEFAULTS, overrides, "cantilever")
    return RodModel("cantilever", cfg)


@register_builder("cantilever")
def _build_cantilever(cfg: dict):
    s, n, L = _clamped_straight_rod(cfg, "cantilever")
    s.add_gravity(0, _vec(cfg["acc_gravity"], "acc_gravity"))
    _add_damping(s, 0, cfg)
    s.finalize()
    nodes = arm_tracking_nodes(n, cfg["n_tracking"])
    return s, [(0, i) for i in nodes], {"length": L}


# ---------------------------------------------------------------------------------- grids
_GRID_DEFAULTS = dict(
    m=2,
    edge_length=None,  # None -> 1/m (the grid spans 1 m)
    n_elements=10,  # per rod
    radius=0.05,
    density=1000.0,
    youngs_modulus=1e7,
    shear_modulus=None,
    alpha_c=27.0 / 28.0,
    origin=[0.0, 0.0, 0.0],
    dt=1e-4,
    sample_dt=0.01,
    damping="damping_constant",
    damping_constant=10.0 / (1000.0 * math.pi * 0.05**2),
    translational_damping_constant=0.0,
    rotational_damping_constant=0.0,
    legacy_nu=10.0,
    joint="fixed",  # "fixed" (rigid corners, R* from the initial frames), "hinge" or "free"
    joint_k=None,  # None -> 0.25·EA/l̂ (of the order of one element's axial stiffness; keeps dt = 1e-4 within the rod.md §9 estimate for 4x4)
    joint_nu=0.0,
    joint_kt=None,  # None -> 0.25·EI/l̂
    joint_nut=0.0,
    clamp_bottom=True,
    force_scale=10.0,  # [N] total out-of-plane force per rod at |u| = 1
    gravity=False,
    acc_gravity=[0.0, 0.0, -9.81],
    n_tracking=6,
    stepper="PositionVerlet",
    allow_unstable_dt=False,
    input_range=[-1.0, 1.0],
)


def grid(m: int = 2, **overrides) -> RodModel:
    """An m×m grid of rods in the x–z plane (docs/theory/rod.md §7.2, §10).

    2m(m+1) rods (12 for m = 2, 40 for m = 4), each one cell edge (1/m m long by default,
    10 elements, arm material). Rod order: first the (m+1) horizontal lines bottom to top
    (rods along +x, m per line, left to right), then the (m+1) vertical lines left to right
    (rods along +z, m per line, bottom to top). d1 = e_y (out of plane) for every rod.

    Junctions join every pair of rod ends meeting there with ``joint`` ("fixed": 1.0.0
    FixedJoint with rest rotation from the initial frames; "hinge" with normal e_y; "free").
    The bottom-edge junctions are clamped (``clamp_bottom``): vertical rods starting there
    get OneEndFixedBC, bottom horizontal rods are fixed at both end nodes/elements.

    Inputs: one uniform out-of-plane (+y) force per rod, total ``force_scale·u`` [N] with
    u ∈ [−1, 1]. Outputs: 6 tracking nodes per rod (72 points / 216 outputs for 2×2, 240 /
    720 for 4×4). ``model.geometry`` has the junction coordinates and the rod list for
    plotting; ``model.plot_segments()`` returns one polyline per rod.
    """
    cfg = _with_overrides(_GRID_DEFAULTS, {**overrides, "m": m}, "grid")
    return RodModel("grid", cfg)


def grid_layout(m: int, edge: float, origin: np.ndarray):
    """Rods of an m×m grid: list of (start, direction, (junction_start, junction_end)).

    Junction (i, j) sits at origin + edge·(i e_x + j e_z), i, j = 0..m.
    """
    rods = []
    ex, ez = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    for j in range(m + 1):  # horizontal lines
        for i in range(m):
            rods.append((origin + edge * (i * ex + j * ez), ex, ((i, j), (i + 1, j))))
    for i in range(m + 1):  # vertical lines
        for j in range(m):
            rods.append((origin + edge * (i * ex + j * ez), ez, ((i, j), (i, j + 1))))
    return rods


@register_builder("grid")
def _build_grid(cfg: dict):
    m = cfg["m"]
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
        raise ValueError(f"m: the grid needs m >= 1 cells per side (an integer), got {m!r}")
    m = int(m)
    edge = cfg.get("edge_length")
    edge = 1.0 / m if edge is None else positive_float(edge, "edge_length")
    n = positive_int(cfg["n_elements"], "n_elements", minimum=2)
    E, G, alpha_c = _moduli(cfg)
    r = positive_float(cfg["radius"], "radius")
    rho = positive_float(cfg["density"], "density")
    origin = _vec(cfg["origin"], "origin")
    normal = np.array([0.0, 1.0, 0.0])
    layout = grid_layout(m, edge, origin)
    s = _core.RodSystem()
    for k, (start, direction, _) in enumerate(layout):
        s.add_straight_rod(
            n,
            start,
            direction,
            normal,
            edge,
            r,
            rho,
            youngs_modulus=E,
            shear_modulus=G,
            alpha_c=alpha_c,
            name=f"grid rod {k}",
        )
    # junction -> rod ends meeting there: (rod, connection index 0 | -1)
    ends: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for k, (_, _, (ja, jb)) in enumerate(layout):
        ends.setdefault(ja, []).append((k, 0))
        ends.setdefault(jb, []).append((k, -1))
    # boundary conditions: bottom junctions clamped
    clamped = set()
    if cfg["clamp_bottom"]:
        for i in range(m + 1):
            clamped.add((i, 0))
        for k, (_, direction, (ja, jb)) in enumerate(layout):
            at_a, at_b = ja in clamped, jb in clamped
            if at_a and at_b:
                s.add_fixed_constraint(k, [0, -1], [0, -1])
            elif at_a:
                s.add_one_end_fixed(k)
    l_hat = edge / n
    A = math.pi * r * r
    k_joint = cfg.get("joint_k")
    k_joint = (
        0.25 * E * A / l_hat
        if k_joint is None
        else positive_float(k_joint, "joint_k", allow_zero=True)
    )
    kt = cfg.get("joint_kt")
    kt = (
        0.25 * E * (A * A / (4 * math.pi)) / l_hat
        if kt is None
        else positive_float(kt, "joint_kt", allow_zero=True)
    )
    nu = positive_float(cfg["joint_nu"], "joint_nu", allow_zero=True)
    nut = positive_float(cfg["joint_nut"], "joint_nut", allow_zero=True)
    joint = cfg["joint"]
    if joint not in ("fixed", "hinge", "free"):
        raise ValueError(f"joint: expected 'fixed', 'hinge' or 'free', got {joint!r}")
    joints = []
    for junction in sorted(ends):
        if junction in clamped:
            continue
        members = ends[junction]
        # every pair of rod ends (a chain would make the junction topology, and with it the
        # response, asymmetric under the grid's mirror symmetry)
        pairs = [
            (members[a], members[b])
            for a in range(len(members))
            for b in range(a + 1, len(members))
        ]
        for (ra, ia), (rb, ib) in pairs:
            if joint == "free":
                s.add_free_joint(ra, ia, rb, ib, k_joint, nu)
            elif joint == "hinge":
                s.add_hinge_joint(ra, ia, rb, ib, k_joint, nu, kt, normal)
            else:
                rest = s.relative_rotation(ra, ia, rb, ib)
                s.add_fixed_joint(ra, ia, rb, ib, k_joint, nu, kt, nut, rest)
            joints.append([int(ra), int(ia), int(rb), int(ib)])
    if cfg["gravity"]:
        for k in range(len(layout)):
            s.add_gravity(k, _vec(cfg["acc_gravity"], "acc_gravity"))
    scale = float(cfg["force_scale"])
    if not math.isfinite(scale):
        raise ValueError("force_scale: must be finite")
    for k in range(len(layout)):
        s.add_actuated_uniform_force(k, normal, scale)
    end_force = cfg.get("end_force")  # optional constant lab-frame force [N] at one rod's end
    if end_force is not None:  # node (a disturbance for robustness tests; not a default key)
        rod = end_force.get("rod") if isinstance(end_force, dict) else None
        if isinstance(rod, bool) or not isinstance(rod, (int, np.integer)):
            raise ValueError(
                f"end_force: expected {{'rod': int, 'force': [fx, fy, fz]}}, got {end_force!r}"
            )
        if not 0 <= int(rod) < len(layout):
            raise ValueError(f"end_force.rod: expected 0..{len(layout) - 1}, got {rod}")
        s.add_endpoint_forces(
            int(rod), np.zeros(3), np.asarray(_vec(end_force["force"], "end_force.force")), 1e-12
        )
    for k in range(len(layout)):
        _add_damping(s, k, cfg)
    s.finalize()
    nodes = arm_tracking_nodes(n, cfg["n_tracking"])
    tracking = [(k, i) for k in range(len(layout)) for i in nodes]
    geometry = {
        "m": m,
        "edge_length": edge,
        "junctions": {
            f"{i},{j}": (origin + edge * np.array([i, 0.0, j])).tolist()
            for i in range(m + 1)
            for j in range(m + 1)
        },
        "rods": [
            {"start": st.tolist(), "direction": d.tolist(), "junctions": [list(ja), list(jb)]}
            for st, d, (ja, jb) in layout
        ],
        "joints": joints,
        "clamped_junctions": sorted(list(c) for c in clamped),
    }
    return s, tracking, geometry
