"""Forcing descriptors of the Forcing mixin (docs/theory/rod.md §7.3, §8).

The built-in classes only *describe* a forcing; `finalize()` compiles them into native C++
forcings. A user subclass of `NoForces` that overrides `apply_forces`/`apply_torques` runs
through the documented slow path: the C++ stepper calls back into Python at every dynamic
stage (a `SlowPathWarning` is issued at finalize). A built-in subclass that overrides those
methods is treated as user code too, so nothing is silently ignored.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array


class SlowPathWarning(UserWarning):
    """A Python-level operator forces the C++ time loop to call back into Python every stage."""


class NoForces:
    """Base class of forcings (PyElastica ``NoForces``).

    Subclass it and override ``apply_forces(system, time)`` and/or ``apply_torques(system,
    time)``; add to ``system.external_forces`` (3, n_nodes) [N, lab frame] and
    ``system.external_torques`` (3, n_elems) [N·m, local frame] in place.
    """

    def apply_forces(self, system, time=np.float64(0.0)) -> None:
        """Add external forces to ``system`` in place (default: nothing)."""

    def apply_torques(self, system, time=np.float64(0.0)) -> None:
        """Add external torques to ``system`` in place (default: nothing)."""


def _vec3(x, owner: str, name: str) -> np.ndarray:
    return as_array(x, f"{owner}: {name}", shape=(3,))


class GravityForces(NoForces):
    """F_ext,i += m_i g (lab frame). ``acc_gravity`` (3,) [m/s²], default (0, -9.80665, 0)."""

    def __init__(self, acc_gravity=None):
        if acc_gravity is None:
            acc_gravity = np.array([0.0, -9.80665, 0.0])
        if len(acc_gravity) != 3:
            raise ValueError("GravityForces: acc_gravity must be a 3D vector")
        self.acc_gravity = _vec3(acc_gravity, "GravityForces", "acc_gravity")


class EndpointForces(NoForces):
    """Forces on the first and last node, ramped linearly over ``ramp_up_time`` [s] (> 0)."""

    def __init__(self, start_force, end_force, ramp_up_time):
        self.start_force = _vec3(start_force, "EndpointForces", "start_force")
        self.end_force = _vec3(end_force, "EndpointForces", "end_force")
        if not float(ramp_up_time) > 0.0:
            raise ValueError(
                f"EndpointForces: ramp_up_time must be > 0 (PyElastica asserts it), got "
                f"{ramp_up_time}"
            )
        self.ramp_up_time = float(ramp_up_time)


class UniformTorques(NoForces):
    """Total lab-frame torque ``torque·direction`` split evenly over the elements."""

    def __init__(self, torque, direction=None):
        direction = np.zeros(3) if direction is None else direction
        self.torque = float(torque) * _vec3(direction, "UniformTorques", "direction")


class UniformForces(NoForces):
    """Total force ``force·direction`` spread over the nodes (half weight at the two ends)."""

    def __init__(self, force, direction=None):
        direction = np.zeros(3) if direction is None else direction
        self.force = float(force) * _vec3(direction, "UniformForces", "direction")


class MuscleTorques(NoForces):
    """PyElastica's travelling-wave muscle torques (docs/theory/rod.md §7.3), same signature."""

    def __init__(
        self,
        base_length,
        b_coeff,
        period,
        wave_number,
        phase_shift,
        direction,
        rest_lengths,
        ramp_up_time,
        with_spline=False,
    ):
        owner = "MuscleTorques"
        if not float(ramp_up_time) > 0.0:
            raise ValueError(f"{owner}: ramp_up_time must be > 0, got {ramp_up_time}")
        if not float(period) > 0.0:
            raise ValueError(f"{owner}: period must be > 0, got {period}")
        self.direction = _vec3(direction, owner, "direction")
        self.period = float(period)
        self.angular_frequency = np.float64(2.0 * np.pi / self.period)
        self.wave_number = float(wave_number)
        self.phase_shift = float(phase_shift)
        self.ramp_up_time = float(ramp_up_time)
        rest_lengths = as_array(rest_lengths, f"{owner}: rest_lengths", ndim=1)
        s = np.cumsum(rest_lengths)
        self.s = s / s[-1]
        if with_spline:
            b_coeff = as_array(b_coeff, f"{owner}: b_coeff", ndim=1)
            if b_coeff.size == 0:
                raise ValueError(f"{owner}: beta spline coefficient array (b_coeff) is empty")
            self.my_spline = _clamped_bspline(b_coeff)(self.s)
        else:
            self.my_spline = np.ones_like(self.s)


def _clamped_bspline(coeffs: np.ndarray, l_centerline: float = 1.0):
    """Cubic B-spline with the given coefficients, used exactly as given, on [0, l_centerline].

    PyElastica's ``_bspline``: control points on linspace(0, 1, n-2), knots clamped with
    multiplicity 4 at both ends. (Its docstring says the end coefficients are zeroed; its code
    does not, and scripts rely on the code, so neither do we: zero them yourself if you want
    a profile that vanishes at the ends.)
    """
    from scipy.interpolate import BSpline

    c = np.array(coeffs, dtype=np.float64)
    degree = 3
    inner = l_centerline * np.linspace(0.0, 1.0, c.size - degree + 1)
    knots = np.concatenate([[inner[0]] * degree, inner, [inner[-1]] * degree])
    return BSpline(knots, c, degree, extrapolate=False)


_DIRECTION_INDEX = {"normal": 0, "binormal": 1, "tangent": 2}


class MuscleTorquesWithVaryingBetaSplines(NoForces):
    """Spline muscle torques of the soft-arm control environment (docs/theory/rod.md §8).

    Signature of Elastica-RL-control (Naughton et al.). A per-element couple in the local
    frame, component ``direction`` (``"normal"`` d1, ``"binormal"`` d2, ``"tangent"`` d3),
    profile α·spline(s) where the spline is the not-a-knot cubic interpolant through
    (linspace(0, L, N+2), [0, a_1..a_N, 0]) and s are the cumulative current element lengths.

    Parameters
    ----------
    base_length : float
        Rod length L [m].
    number_of_control_points : int
        N ≥ 2.
    points_func_array : list, ndarray (N,) or callable(time) -> (N,)
        Target activations. A list/array may be edited in place between steps (RL style); it
        is re-read before every C++ run segment. A callable runs on the Python slow path.
    muscle_torque_scale : float
        α [N·m].
    direction : {"normal", "binormal", "tangent"}
    step_skip : int
        Kept for signature compatibility (the recorder samples every step_skip calls).
    max_rate_of_change_of_activation : float
        Per-update rate limit (np.inf for an immediate jump).
    torque_profile_recorder : dict or None
        Optional dict with list entries "time", "torque_mag", "element_position", filled
        every step_skip calls. Giving one selects the Python slow path.

    This class also works unchanged under PyElastica (it is a plain ``NoForces`` subclass
    there), which is how the reference tests run it.
    """

    def __init__(
        self,
        base_length,
        number_of_control_points,
        points_func_array,
        muscle_torque_scale,
        direction,
        step_skip=1,
        max_rate_of_change_of_activation=0.01,
        torque_profile_recorder=None,
        **kwargs,
    ):
        owner = "MuscleTorquesWithVaryingBetaSplines"
        if kwargs:
            raise TypeError(f"{owner}: unexpected keyword argument(s) {sorted(kwargs)}")
        if direction not in _DIRECTION_INDEX:
            raise ValueError(
                f"{owner}: direction must be 'normal', 'binormal' or 'tangent', got {direction!r}"
            )
        n = int(number_of_control_points)
        if n < 2:
            raise ValueError(f"{owner}: number_of_control_points must be >= 2, got {n}")
        if not float(base_length) > 0.0:
            raise ValueError(f"{owner}: base_length must be > 0, got {base_length}")
        rate = float(max_rate_of_change_of_activation)
        if not rate > 0.0:
            raise ValueError(f"{owner}: max_rate_of_change_of_activation must be > 0, got {rate}")
        self.base_length = float(base_length)
        self.number_of_control_points = n
        self.points_func_array = points_func_array
        self.muscle_torque_scale = float(muscle_torque_scale)
        self.direction = _DIRECTION_INDEX[direction]
        self.direction_name = direction
        self.step_skip = int(step_skip)
        self.max_rate = rate
        self.torque_profile_recorder = torque_profile_recorder
        self.points_cached = np.zeros(n + 2)
        self.abscissae = np.linspace(0.0, self.base_length, n + 2)
        self._torque_magnitude = None
        self._counter = 0
        if not callable(points_func_array):
            self.current_targets()  # validate shape now

    def current_targets(self) -> np.ndarray:
        """The N target activations at this moment (list/array read as is)."""
        owner = "MuscleTorquesWithVaryingBetaSplines"
        raw = self.points_func_array
        return as_array(raw, f"{owner}: points_func_array", shape=(self.number_of_control_points,))

    def _profile(self, system, targets: np.ndarray) -> np.ndarray:
        from scipy.interpolate import make_interp_spline

        y = self.points_cached[1:-1]
        delta = targets - y
        y += np.sign(delta) * np.minimum(self.max_rate, np.abs(delta))
        spline = make_interp_spline(self.abscissae, self.points_cached)
        s = np.cumsum(system.lengths)
        return self.muscle_torque_scale * spline(s)

    def apply_torques(self, system, time=np.float64(0.0)) -> None:
        """Python implementation (the reference; softkoop compiles list/array inputs)."""
        raw = self.points_func_array
        targets = np.array(raw(time) if callable(raw) else raw, dtype=np.float64).reshape(-1)
        # Elastica-RL-control compares the target with the rate-limited cache, so a finite
        # max rate keeps ramping at every call until the target is reached.
        if self._torque_magnitude is None or not np.array_equal(targets, self.points_cached[1:-1]):
            self._torque_magnitude = self._profile(system, targets)
        system.external_torques[self.direction, :] += self._torque_magnitude
        rec = self.torque_profile_recorder
        if rec is not None:
            if self._counter % self.step_skip == 0:
                rec["time"].append(float(time))
                rec["torque_mag"].append(self._torque_magnitude.copy())
                rec["element_position"].append(np.cumsum(system.lengths))
            self._counter += 1


class EndpointForcesSinusoidal(NoForces):
    """PyElastica's sinusoidal endpoint forces (lab frame), same signature.

    Until ``ramp_up_time`` [s] (>= 0) node 0 gets −2·``start_force_mag``·n and the last node
    −2·``end_force_mag``·n; afterwards each gets its magnitude [N] times
    cos(π/2 (t − T))·r + sin(π/2 (t − T))·n, with n = ``normal_direction`` (3,), default
    (0, 1, 0), and r = n × ``tangent_direction`` (3,), default (0, 0, 1). The directions are
    used as given (not normalised), as in PyElastica.
    """

    def __init__(
        self,
        start_force_mag,
        end_force_mag,
        ramp_up_time=0.0,
        tangent_direction=None,
        normal_direction=None,
    ):
        owner = "EndpointForcesSinusoidal"
        self.start_force_mag = np.float64(start_force_mag)
        self.end_force_mag = np.float64(end_force_mag)
        for name, v in (
            ("start_force_mag", self.start_force_mag),
            ("end_force_mag", self.end_force_mag),
        ):
            if not np.isfinite(v):
                raise ValueError(f"{owner}: {name} must be finite, got {v}")
        if normal_direction is None:
            normal_direction = np.array([0.0, 1.0, 0.0])
        if tangent_direction is None:
            tangent_direction = np.array([0.0, 0.0, 1.0])
        self.normal_direction = _vec3(normal_direction, owner, "normal_direction")
        tangent = _vec3(tangent_direction, owner, "tangent_direction")
        self.roll_direction = np.cross(self.normal_direction, tangent)
        if not float(ramp_up_time) >= 0.0:
            raise ValueError(
                f"{owner}: ramp_up_time must be >= 0 (PyElastica asserts it), got {ramp_up_time}"
            )
        self.ramp_up_time = np.float64(ramp_up_time)


class SlenderBodyTheory(NoForces):
    """Slender-body-theory drag of a rod in a viscous fluid (PyElastica ``SlenderBodyTheory``;
    Gazzola et al., R. Soc. Open Sci. 2018, Eq. 4.13).

    Per element f = −4πμ l / ln(L/r) · (I − ½ t tᵀ) v̄ (L the current total length, r the
    current radius, t the unit tangent, v̄ the mass-weighted element velocity), split half and
    half onto its two nodes. ``dynamic_viscosity`` μ [Pa·s], finite and >= 0.
    """

    def __init__(self, dynamic_viscosity):
        mu = np.float64(dynamic_viscosity)
        if not (np.isfinite(mu) and mu >= 0.0):
            raise ValueError(
                f"SlenderBodyTheory: dynamic_viscosity must be finite and >= 0, got {dynamic_viscosity}"
            )
        self.dynamic_viscosity = mu


BUILTIN_FORCINGS = (
    GravityForces,
    EndpointForces,
    UniformTorques,
    UniformForces,
    MuscleTorques,
    MuscleTorquesWithVaryingBetaSplines,
    EndpointForcesSinusoidal,
    SlenderBodyTheory,
)


def overrides_python(obj, base, methods) -> bool:
    """True when type(obj) replaces any of ``methods`` of its built-in ``base`` class."""
    return any(getattr(type(obj), m) is not getattr(base, m) for m in methods)
