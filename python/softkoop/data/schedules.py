"""Input schedules in [-1, 1]^m for identification data.

A schedule turns ``(root_seed, trajectory_index)`` into an input sequence ``U`` of shape
``(n_steps, n_inputs)``; ``U[k]`` is held constant over the sample interval
``[k Ts, (k+1) Ts)`` (zero-order hold, the simulator's convention). The random stream of
trajectory ``i`` is ``numpy.random.Generator(PCG64(SeedSequence([root_seed, i])))``, so it
depends on the root seed and the index alone: trajectory 517 is the same whether it is generated
alone, in a chunk of 64, on another Dask worker or after a resume.

Kinds
-----
``step``
    One constant vector drawn uniformly from [-a, a]^m, held for the whole trajectory (the
    thesis' choice: constant spline torques, the arm settles to a steady shape).
``piecewise``
    Piecewise-constant random: a new uniform vector every ``hold`` seconds.
``smooth``
    Smoothed random: uniform knots every ``hold`` seconds joined by a monotone cubic (PCHIP)
    interpolant, which never overshoots its knots, so the signal stays inside [-a, a].
``chirp``
    ``a sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T)) + phi_j)`` with a random phase per input;
    ``f0 == f1`` gives a sinusoid.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from softkoop._validation import positive_float, positive_int

__all__ = [
    "SCHEDULE_KINDS",
    "Schedule",
    "trajectory_rng",
    "step_input",
    "piecewise_constant",
    "smoothed_random",
    "chirp",
]

SCHEDULE_KINDS = ("step", "piecewise", "smooth", "chirp")


def trajectory_rng(root_seed: int, index: int) -> np.random.Generator:
    """The random generator of trajectory ``index`` under ``root_seed`` (both integers >= 0)."""
    root_seed = positive_int(root_seed, "root_seed", minimum=0)
    index = positive_int(index, "index", minimum=0)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([root_seed, index])))


def _amplitude(amplitude) -> float:
    a = positive_float(amplitude, "amplitude")
    if a > 1.0:
        raise ValueError(f"amplitude: must be in (0, 1] (inputs live in [-1, 1]), got {amplitude}")
    return a


def step_input(
    n_steps: int, n_inputs: int, rng: np.random.Generator, *, amplitude: float = 1.0
) -> np.ndarray:
    """Constant input: one vector ~ U[-a, a]^m repeated ``n_steps`` times. Shape (n_steps, n_inputs)."""
    n_steps, n_inputs, a = (
        positive_int(n_steps, "n_steps"),
        positive_int(n_inputs, "n_inputs", minimum=0),
        _amplitude(amplitude),
    )
    level = rng.uniform(-a, a, size=n_inputs)
    return np.tile(level, (n_steps, 1))


def piecewise_constant(
    n_steps: int,
    n_inputs: int,
    rng: np.random.Generator,
    *,
    hold_steps: int,
    amplitude: float = 1.0,
) -> np.ndarray:
    """A new U[-a, a]^m vector every ``hold_steps`` samples. Shape (n_steps, n_inputs)."""
    n_steps, n_inputs, a = (
        positive_int(n_steps, "n_steps"),
        positive_int(n_inputs, "n_inputs", minimum=0),
        _amplitude(amplitude),
    )
    hold_steps = positive_int(hold_steps, "hold_steps")
    n_levels = math.ceil(n_steps / hold_steps)
    levels = rng.uniform(-a, a, size=(n_levels, n_inputs))
    return np.ascontiguousarray(np.repeat(levels, hold_steps, axis=0)[:n_steps])


def smoothed_random(
    n_steps: int,
    n_inputs: int,
    rng: np.random.Generator,
    *,
    hold_steps: int,
    amplitude: float = 1.0,
) -> np.ndarray:
    """Uniform knots every ``hold_steps`` samples joined by PCHIP; stays in [-a, a]. Shape (n_steps, n_inputs)."""
    from scipy.interpolate import PchipInterpolator

    n_steps, n_inputs, a = (
        positive_int(n_steps, "n_steps"),
        positive_int(n_inputs, "n_inputs", minimum=0),
        _amplitude(amplitude),
    )
    hold_steps = positive_int(hold_steps, "hold_steps")
    n_knots = math.ceil(n_steps / hold_steps) + 1
    knots = rng.uniform(-a, a, size=(n_knots, n_inputs))
    if n_inputs == 0:
        return np.empty((n_steps, 0))
    k = np.arange(n_steps, dtype=float)
    u = PchipInterpolator(np.arange(n_knots) * float(hold_steps), knots, axis=0)(k)
    # PCHIP is bounded by its knots up to rounding; clip the last ulp so [-a, a] holds exactly.
    return np.ascontiguousarray(np.clip(u, -a, a))


def chirp(
    n_steps: int,
    n_inputs: int,
    rng: np.random.Generator,
    *,
    dt: float,
    f0: float,
    f1: float,
    amplitude: float = 1.0,
) -> np.ndarray:
    """Linear chirp from ``f0`` to ``f1`` Hz over the trajectory, random phase per input.

    Sampled at ``t_k = k dt``; ``f0 == f1`` is a sinusoid. Shape (n_steps, n_inputs).
    """
    n_steps, n_inputs, a = (
        positive_int(n_steps, "n_steps"),
        positive_int(n_inputs, "n_inputs", minimum=0),
        _amplitude(amplitude),
    )
    dt = positive_float(dt, "dt")
    f0 = positive_float(f0, "f0", allow_zero=True)
    f1 = positive_float(f1, "f1", allow_zero=True)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=n_inputs)
    t = np.arange(n_steps, dtype=float) * dt
    duration = n_steps * dt
    arg = 2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / duration)
    return np.ascontiguousarray(a * np.sin(arg[:, None] + phase[None, :]))


@dataclass(frozen=True)
class Schedule:
    """A reproducible input-schedule family (see the module docstring for the kinds).

    Parameters
    ----------
    kind
        ``"step"``, ``"piecewise"``, ``"smooth"`` or ``"chirp"``.
    amplitude
        Inputs lie in [-amplitude, amplitude]^m, 0 < amplitude <= 1.
    hold
        Hold time in seconds between new random levels / knots (``piecewise``, ``smooth``).
    f0, f1
        Start / end frequency in Hz (``chirp``).
    """

    kind: str = "step"
    amplitude: float = 1.0
    hold: float = 0.5
    f0: float = 0.1
    f1: float = 2.0

    def __post_init__(self):
        if self.kind not in SCHEDULE_KINDS:
            raise ValueError(
                f"kind: {self.kind!r} is not a schedule kind; allowed: {', '.join(SCHEDULE_KINDS)}"
            )
        _amplitude(self.amplitude)
        positive_float(self.hold, "hold")
        positive_float(self.f0, "f0", allow_zero=True)
        positive_float(self.f1, "f1", allow_zero=True)

    @classmethod
    def from_config(cls, cfg: dict) -> "Schedule":
        """Build from a resolved ``[schedule]`` table (keys kind, amplitude, hold, f0, f1)."""
        return cls(**{k: cfg[k] for k in ("kind", "amplitude", "hold", "f0", "f1")})

    def to_dict(self) -> dict:
        return asdict(self)

    def hold_steps(self, dt: float) -> int:
        """``hold`` in samples of ``dt`` (at least 1)."""
        return max(1, int(round(self.hold / positive_float(dt, "dt"))))

    def sample(
        self, n_steps: int, n_inputs: int, dt: float, root_seed: int, index: int
    ) -> np.ndarray:
        """Inputs of trajectory ``index``: shape (n_steps, n_inputs), float64, in [-1, 1].

        Parameters
        ----------
        n_steps
            Number of input samples T (the simulator returns T + 1 outputs).
        n_inputs
            Input dimension m.
        dt
            Sample time Ts in seconds.
        root_seed, index
            The only sources of randomness (see :func:`trajectory_rng`).
        """
        rng = trajectory_rng(root_seed, index)
        if self.kind == "step":
            return step_input(n_steps, n_inputs, rng, amplitude=self.amplitude)
        if self.kind == "piecewise":
            return piecewise_constant(
                n_steps, n_inputs, rng, hold_steps=self.hold_steps(dt), amplitude=self.amplitude
            )
        if self.kind == "smooth":
            return smoothed_random(
                n_steps, n_inputs, rng, hold_steps=self.hold_steps(dt), amplitude=self.amplitude
            )
        return chirp(
            n_steps, n_inputs, rng, dt=dt, f0=self.f0, f1=self.f1, amplitude=self.amplitude
        )

    def sample_batch(
        self, n_steps: int, n_inputs: int, dt: float, root_seed: int, indices
    ) -> np.ndarray:
        """Stack :meth:`sample` over ``indices``: shape (len(indices), n_steps, n_inputs)."""
        return np.stack([self.sample(n_steps, n_inputs, dt, root_seed, int(i)) for i in indices])
