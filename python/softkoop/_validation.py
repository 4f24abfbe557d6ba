"""Argument normalisation shared by the Python layer.

Policy lives here, not in C++: arrays are converted to C-contiguous float64, checked for
shape and finiteness, and every error is a ValueError (or TypeError) naming the argument and
saying what to change. The bindings check again, so nothing unchecked reaches C++.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def as_array(
    x,
    name: str,
    *,
    ndim: int | Sequence[int] | None = None,
    shape: Sequence[int | None] | None = None,
    finite: bool = True,
    dtype=np.float64,
) -> np.ndarray:
    """Return ``x`` as a C-contiguous array of ``dtype`` after checking it.

    ``shape`` entries that are ``None`` match any size. Raises ValueError/TypeError naming
    ``name`` with the expected and received shapes.
    """
    if type(x) is np.ndarray and x.dtype == dtype and x.flags.c_contiguous:
        # already what is asked for (the per-sample calls of the controllers): no conversion
        arr = x
    else:
        arr = _converted(x, name, dtype)
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in allowed:
            want = " or ".join(f"{d}-D" for d in allowed)
            raise ValueError(f"{name}: expected a {want} array, got shape {arr.shape}")
    if shape is not None:
        if arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape)
        ):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    # a finite sum proves every entry finite in one reduction; otherwise check entry by entry
    # (the sum of finite entries can overflow)
    if finite and arr.size and not _sum_is_finite(arr) and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name}: contains NaN or inf (first at index {tuple(int(i) for i in bad)}); "
            "remove or impute non-finite values"
        )
    return arr


def _converted(x, name: str, dtype) -> np.ndarray:
    """``x`` as a C-contiguous numeric array of ``dtype``; TypeError/ValueError naming ``name``."""
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name}: could not be converted to an array ({exc})") from None
    if arr.dtype == object:
        raise TypeError(
            f"{name}: expected a numeric array, got dtype=object (ragged or mixed input?)"
        )
    if np.iscomplexobj(arr):
        raise TypeError(f"{name}: complex values are not supported")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise TypeError(f"{name}: expected a numeric array, got dtype={arr.dtype}")
    return np.ascontiguousarray(arr, dtype=dtype)


def _sum_is_finite(arr: np.ndarray) -> bool:
    """Whether the sum of a floating array is finite (then so is every entry). The sum of
    finite entries can overflow (the caller then checks entry by entry): no warning for it."""
    if arr.dtype.kind != "f":
        return False
    with np.errstate(over="ignore", invalid="ignore"):
        return math.isfinite(arr.sum())


def as_square(x, name: str, n: int | None = None) -> np.ndarray:
    """A finite float64 square matrix (optionally of size n)."""
    a = as_array(x, name, ndim=2)
    if a.shape[0] != a.shape[1]:
        raise ValueError(f"{name}: expected a square matrix, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name}: expected shape ({n}, {n}), got {a.shape}")
    return a


def check_symmetric(a: np.ndarray, name: str, rtol: float = 1e-10) -> None:
    """Raise ValueError unless ``a`` is symmetric to relative tolerance ``rtol``."""
    scale = max(1.0, float(np.max(np.abs(a)))) if a.size else 1.0
    asym = float(np.max(np.abs(a - a.T))) if a.size else 0.0
    if asym > rtol * scale:
        raise ValueError(
            f"{name}: matrix is not symmetric (max |A - A^T| = {asym:.3g}); pass (A + A.T)/2 if intended"
        )


def positive_int(x, name: str, minimum: int = 1) -> int:
    """An integer >= minimum (bools rejected)."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer, got {type(x).__name__}")
    if x < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {x}")
    return int(x)


def positive_float(x, name: str, *, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with allow_zero)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {type(x).__name__}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}: must be finite and {bound}, got {x}")
    return v
