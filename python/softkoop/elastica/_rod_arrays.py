"""The arrays of a PyElastica 1.0.0 rod and the section formulas its factories share.

The straight and the ring factory of `CosseratRod` (``_rod`` and ``_ring_rod``) build the same
arrays; this module holds what both need, so neither imports the other's module at load time.
"""

from __future__ import annotations

import numpy as np

# Names of the arrays users read; the layout kind says how the engine buffer maps to them.
_VECTOR_FIELDS = (
    "position_collection",
    "velocity_collection",
    "acceleration_collection",
    "omega_collection",
    "alpha_collection",
    "tangents",
    "sigma",
    "kappa",
    "rest_sigma",
    "rest_kappa",
    "internal_stress",
    "internal_couple",
    "internal_forces",
    "internal_torques",
    "external_forces",
    "external_torques",
)
_MATRIX_FIELDS = (
    "director_collection",
    "mass_second_moment_of_inertia",
    "inv_mass_second_moment_of_inertia",
    "shear_matrix",
    "bend_matrix",
)
_SCALAR_FIELDS = (
    "radius",
    "density",
    "volume",
    "mass",
    "lengths",
    "rest_lengths",
    "dilatation",
    "dilatation_rate",
    "voronoi_dilatation",
    "rest_voronoi_lengths",
)
ARRAY_FIELDS = _VECTOR_FIELDS + _MATRIX_FIELDS + _SCALAR_FIELDS
VECTOR_FIELDS, MATRIX_FIELDS, SCALAR_FIELDS = _VECTOR_FIELDS, _MATRIX_FIELDS, _SCALAR_FIELDS

_TOL = 1e-14  # elastica.utils.Tolerance.atol()

ALPHA_C = 27.0 / 28.0  # shear correction factor of a circular section (PyElastica's)


def check_factory_kwargs(owner: str, nu, kwargs: dict) -> None:
    """The errors PyElastica 1.0.0's rod factories raise for removed or unknown arguments."""
    if nu is not None:
        raise ValueError(
            f"{owner}: the option to set damping coefficient (nu) for the rod "
            "during rod initialisation is deprecated (PyElastica >= 0.3.1); derive the "
            "simulator from the Damping mixin and use AnalyticalLinearDamper instead"
        )
    if "poisson_ratio" in kwargs:
        raise NameError(
            f"{owner}: Poisson's ratio is deprecated for Cosserat Rod for "
            "clarity. Please provide shear_modulus instead."
        )
    allowed = {"shear_modulus", "position", "directors", "rest_sigma", "rest_kappa"}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise TypeError(
            f"{owner}: unexpected keyword argument(s) {unknown}; accepted: {sorted(allowed)}"
        )


def per_element(x, n: int, owner: str, name: str) -> np.ndarray:
    """A scalar or (n,) argument as an (n,) array of values > 0."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] != n):
        raise ValueError(
            f"{owner}: {name} must be a scalar or have shape ({n},), got shape {a.shape}"
        )
    out = np.empty(n)
    out[:] = a
    if not np.all(np.isfinite(out)) or np.any(out <= _TOL):
        raise ValueError(f"{owner}: {name} has to be greater than 0")
    return out


def section_arrays(radius, density, rest_lengths, E, G):
    """Per-element mass inertia J and its inverse, shear matrix S, bend matrix Be (before the
    Voronoi averaging) (3, 3, n) and volume (n,) of circular sections, as PyElastica's
    ``allocate``: J = ρ l̂ (A²/4π, A²/4π, A²/2π), S = (α_c G A, α_c G A, E A),
    Be = (E I, E I, G 2I)."""
    n = radius.shape[0]
    A0 = np.pi * radius * radius
    I1 = A0 * A0 / (4.0 * np.pi)
    I3 = 2.0 * I1
    J = np.zeros((3, 3, n))
    Jdiag = np.stack([I1, I1, I3]) * (density * rest_lengths)
    J[0, 0], J[1, 1], J[2, 2] = Jdiag
    J_inv = np.zeros((3, 3, n))
    J_inv[0, 0], J_inv[1, 1], J_inv[2, 2] = 1.0 / Jdiag
    S = np.zeros((3, 3, n))
    S[0, 0] = S[1, 1] = ALPHA_C * G * A0
    S[2, 2] = E * A0
    Be = np.zeros((3, 3, n))
    Be[0, 0] = E * I1
    Be[1, 1] = E * I1
    Be[2, 2] = G * I3
    return J, J_inv, S, Be, np.pi * radius**2 * rest_lengths


def voronoi_average(values, lengths):
    """Length-weighted mean of consecutive entries (last axis): PyElastica's Voronoi bend
    matrix (a ring passes its values and lengths with the first appended)."""
    return (values[..., 1:] * lengths[1:] + values[..., :-1] * lengths[:-1]) / (
        lengths[1:] + lengths[:-1]
    )


def inverse_rotate(Q: np.ndarray) -> np.ndarray:
    """κ·D̂ between consecutive directors, the log map of theory/rod.md §3 (PyElastica 1.0.0 clipping)."""
    # M_ab = Σ_c Q_{j+1}[a,c] Q_j[b,c]
    M = np.einsum("acj,bcj->abj", Q[:, :, 1:], Q[:, :, :-1])
    w = np.stack([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    tr = np.clip(M[0, 0] + M[1, 1] + M[2, 2], -1.0, 3.0)
    theta = np.arccos(0.5 * tr - 0.5) + 1e-14
    return -0.5 * theta / np.sin(theta) * w
