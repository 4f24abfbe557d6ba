"""The arm's tip set point as a planar bend: the problem the closed-form planar statics solves.

A tip set point ``(x, y, z)`` is reached by a bend in the vertical plane through it, at azimuth
φ = atan2(y, x). In that plane the target is one node (the tip) at ``(hypot(x, y), z)``
(lateral, axial). The binormal values Y of :class:`softkoop.shapes.ArmPlanarStatics` bend the
arm towards +x; the muscle inputs ``(−sin φ·Y, cos φ·Y)`` on (normal, binormal) bend it towards
φ, and the planar equilibrium rotated by φ about z is the 3-D one (round cross-section,
B11 = B22). The letters are the same construction at φ = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlanarBend", "planar_tip_bend", "planar_letter_bend"]


@dataclass(frozen=True)
class PlanarBend:
    """A planar bend problem of the arm at azimuth ``azimuth_rad``.

    Attributes
    ----------
    azimuth_rad : float
        Azimuth φ of the bending plane about z [rad].
    dense : (n_elements + 1, 2) ndarray
        Target node positions in the bending plane (lateral, axial) [m].
    weights : (n_elements + 1,) ndarray or None
        Node weights of the fit (None: every node but the clamped base).
    bound : float
        Bound on the binormal values Y such that both input components stay within the input
        bound (``input_bound / max(|cos φ|, |sin φ|)``).
    """

    azimuth_rad: float
    dense: np.ndarray
    weights: np.ndarray | None
    bound: float

    def inputs(self, values) -> np.ndarray:
        """Muscle inputs (2·n_control_points,) on (normal, binormal) of planar values Y."""
        v = np.asarray(values, dtype=np.float64)
        return np.concatenate([-np.sin(self.azimuth_rad) * v, np.cos(self.azimuth_rad) * v])

    def rotation(self) -> np.ndarray:
        """(3, 3) rotation by φ about z: planar (x–z) equilibrium → the bend at azimuth φ."""
        c, s = np.cos(self.azimuth_rad), np.sin(self.azimuth_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def planar_tip_bend(n_elements: int, tip, input_bound: float) -> PlanarBend:
    """The planar bend that puts the tip node at ``tip`` (3,) [m] with inputs in ±``input_bound``.

    ``n_elements`` is the arm's element count (the bend fits its n_elements + 1 nodes, only the
    tip weighted)."""
    tip = np.asarray(tip, dtype=np.float64).reshape(-1)
    if tip.shape != (3,) or not np.all(np.isfinite(tip)):
        raise ValueError(f"tip: expected 3 finite coordinates [m], got {tip!r}")
    if not input_bound > 0:
        raise ValueError(f"input_bound: must be positive, got {input_bound!r}")
    phi = float(np.arctan2(tip[1], tip[0]))
    dense = np.zeros((int(n_elements) + 1, 2))
    dense[-1] = [np.hypot(tip[0], tip[1]), tip[2]]
    w = np.zeros(int(n_elements) + 1)
    w[-1] = 1.0
    return PlanarBend(
        azimuth_rad=phi,
        dense=dense,
        weights=w,
        bound=float(input_bound) / max(abs(np.cos(phi)), abs(np.sin(phi))),
    )


def planar_letter_bend(dense, input_bound: float) -> PlanarBend:
    """The planar bend (φ = 0, binormal muscle only) onto the letter's nodes ``dense``
    (n_elements + 1, 2) (lateral, axial) [m], inputs in ±``input_bound``."""
    return PlanarBend(
        azimuth_rad=0.0,
        dense=np.asarray(dense, dtype=np.float64),
        weights=None,
        bound=float(input_bound),
    )
