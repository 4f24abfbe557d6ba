"""``elastica.utils`` layout: the helpers scripts import (tolerances, dimensions, the beta
spline of MuscleTorques)."""

from __future__ import annotations

import math

import numpy as np

from ._forces import _clamped_bspline
from ._unsupported import missing_names


class MaxDimension:
    """Spatial dimension (3)."""

    @staticmethod
    def value() -> int:
        return 3


class Tolerance:
    """Library-wide tolerances, PyElastica's values."""

    @staticmethod
    def atol() -> float:
        """Absolute tolerance: 1e4 machine epsilons."""
        return float(np.finfo(np.float64).eps * 1e4)

    @staticmethod
    def rtol() -> float:
        """Relative tolerance: 1e11 machine epsilons."""
        return float(np.finfo(np.float64).eps * 1e11)


def isqrt(num: int) -> int:
    """Integer square root (floor) of a non-negative int; ValueError for a negative one."""
    return math.isqrt(num)


def _bspline(t_coeff, l_centerline=np.float64(1.0)):
    """PyElastica's beta spline: ``(spline, control_points, coefficients)``; the spline is
    clamped cubic on l_centerline·[0, 1] with the coefficients used exactly as given."""
    t_coeff = np.asarray(t_coeff, dtype=np.float64)
    spline = _clamped_bspline(t_coeff, float(l_centerline))
    ctr_pts = l_centerline * np.linspace(0.0, 1.0, t_coeff.shape[0] - 2)
    return spline, ctr_pts, t_coeff


__all__ = ["MaxDimension", "Tolerance", "isqrt"]
__getattr__ = missing_names(
    "softkoop.elastica.utils",
    {
        "perm_parity": "permutation parity helper",
        "grouper": "iteration helper",
        "extend_instance": "mixin injection helper",
    },
)
