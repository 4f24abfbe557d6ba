"""Ring (periodic) rods: PyElastica 1.0.0's ``CosseratRod.ring_rod`` arrays, and the padded open
rod the engine runs a ring as.

A ring of n elements has n nodes and n Voronoi regions. The engine's kernels work on open
chains, so the ring is stored as PyElastica's memory block stores it: an open rod of n + 2
elements whose first and last entries are ghost copies (nodes [n−1 | 0…n−1 | 0 1], elements
[n−1 | 0…n−1 | 0], Voronoi regions [n−1 | 0…n−1]); the engine rewrites the ghosts after the
constraints (`Engine.add_ring_boundary`). The rod the script holds sees the real entries.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_int

from . import _constraints as bc
from . import _damping as dmp
from . import _forces as frc
from ._errors import unsupported
from ._rod_arrays import (
    ALPHA_C,
    MATRIX_FIELDS,
    SCALAR_FIELDS,
    VECTOR_FIELDS,
    inverse_rotate,
    per_element,
    section_arrays,
    voronoi_average,
)

# Which arrays live on nodes and on Voronoi regions; all other rod arrays live on elements.
NODE_FIELDS = frozenset(
    {
        "position_collection",
        "velocity_collection",
        "acceleration_collection",
        "internal_forces",
        "external_forces",
        "mass",
    }
)
VORONOI_FIELDS = frozenset(
    {
        "kappa",
        "rest_kappa",
        "internal_couple",
        "bend_matrix",
        "voronoi_dilatation",
        "rest_voronoi_lengths",
    }
)


# Boundary conditions a ring takes: by node/element index, which maps onto the padded rod.
_RING_CONSTRAINTS = (bc.FreeBC, bc.OneEndFixedBC, bc.FixedConstraint, bc.GeneralConstraint)


def padded_index(name: str, n: int) -> np.ndarray:
    """Indices into the ring's array ``name`` that make the padded rod's array."""
    if name in NODE_FIELDS:
        return np.r_[n - 1, np.arange(n), 0, 1]
    if name in VORONOI_FIELDS:
        return np.r_[n - 1, np.arange(n)]
    return np.r_[n - 1, np.arange(n), 0]


def real_slice(n: int) -> slice:
    """The real entries of any padded array (the ring rod's view): 1 … n."""
    return slice(1, n + 1)


def _norms(d: np.ndarray) -> np.ndarray:
    """Column norms of a (3, m) array in PyElastica's ``_batch_norm`` order."""
    return np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])


def _initial_strains(position, directors, rest_lengths, rest_voronoi_lengths):
    """σ and κ of a padded ring's initial state, in the float order of PyElastica's
    ``_compute_shear_stretch_strains`` and ``_compute_bending_twist_strains``."""

    diff = position[..., 1:] - position[..., :-1]
    lengths = _norms(diff) + 1e-14
    tangents = diff / lengths
    sigma = (lengths / rest_lengths) * np.einsum("ijk,jk->ik", directors, tangents)
    sigma[2] -= 1.0
    return sigma, inverse_rotate(directors) / rest_voronoi_lengths


def ring_rod_arrays(
    n_elements,
    ring_center_position,
    direction,
    normal,
    base_length,
    base_radius,
    density,
    E,
    kwargs,
):
    """The arrays PyElastica 1.0.0's ``allocate(..., ring_rod_flag=True)`` builds, plus (E, G).

    As there, the derived state (lengths, strains, rest_sigma/rest_kappa if left zero) is
    only evaluated when the simulator is finalized.
    """
    owner = "CosseratRod.ring_rod"
    n = positive_int(n_elements, f"{owner}: n_elements")
    if n < 3:
        raise ValueError(f"{owner}: n_elements must be >= 3, got {n}")
    allowed = {"shear_modulus", "position", "directors", "rest_sigma", "rest_kappa"}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise TypeError(
            f"{owner}: unexpected keyword argument(s) {unknown}; accepted: {sorted(allowed)}"
        )
    center = as_array(ring_center_position, f"{owner}: ring_center_position", shape=(3,))
    direction = as_array(direction, f"{owner}: direction", shape=(3,))
    normal = as_array(normal, f"{owner}: normal", shape=(3,)).copy()
    base_length = np.float64(base_length)
    if not base_length > 1e-14:
        raise ValueError(f"{owner}: base_length must be > 0, got {base_length}")
    for name, v in (("normal", normal), ("direction", direction)):
        if not np.sqrt(np.dot(v, v)) > 1e-14:
            raise ValueError(f"{owner}: {name} must be a non-zero 3-vector, got {v}")
    E = float(E)
    G = kwargs.get("shear_modulus")
    G = E / (2.0 * (1.0 + 0.5)) if not G else float(G)

    position = kwargs.get("position")
    if position is None:
        binormal = np.cross(direction, normal)
        position = np.zeros((3, n))
        for i in range(n):
            position[..., i] = (
                base_length
                / (2 * np.pi)
                * (np.cos(2 * np.pi / n * i) * binormal + np.sin(2 * np.pi / n * i) * direction)
            ) + center
    else:
        position = as_array(position, f"{owner}: position", shape=(3, n)).copy()
    closed = np.hstack((position, position[..., 0].reshape(3, 1)))
    diff = closed[..., 1:] - closed[..., :-1]
    rest_lengths = _norms(diff)
    tangents = diff / rest_lengths
    normal /= np.linalg.norm(normal)
    directors = kwargs.get("directors")
    if directors is None:
        normals = np.repeat(normal[:, np.newaxis], n, axis=1)
        if not np.allclose(np.einsum("ij,ij->j", normals, tangents), 0.0, rtol=0, atol=1e-14):
            raise ValueError(f"{owner}: normal must be perpendicular to the ring's tangents")
        directors = np.zeros((3, 3, n))
        directors[0, ...] = normals
        directors[1, ...] = np.cross(tangents, normals, axisa=0, axisb=0, axisc=0)
        directors[2, ...] = tangents
    else:
        directors = as_array(directors, f"{owner}: directors", shape=(3, 3, n)).copy()

    radius = per_element(base_radius, n, owner, "base_radius")
    density_arr = per_element(density, n, owner, "density")
    J, J_inv, S, Be, volume = section_arrays(radius, density_arr, rest_lengths, E, G)
    wrapped = np.hstack((rest_lengths, rest_lengths[0]))  # the ring closes on element 0
    B = voronoi_average(np.concatenate((Be, Be[..., :1]), axis=-1), wrapped)
    mass = density_arr * volume  # a ring has one node per element

    rest_sigma = kwargs.get("rest_sigma")
    rest_sigma = (
        np.zeros((3, n))
        if rest_sigma is None
        else as_array(rest_sigma, f"{owner}: rest_sigma", shape=(3, n)).copy()
    )
    rest_kappa = kwargs.get("rest_kappa")
    rest_kappa = (
        np.zeros((3, n))
        if rest_kappa is None
        else as_array(rest_kappa, f"{owner}: rest_kappa", shape=(3, n)).copy()
    )
    # Everything else starts at zero; the strains are evaluated at finalize, as in PyElastica.
    arrays = {name: np.zeros((3, n)) for name in VECTOR_FIELDS}
    arrays.update({name: np.zeros((3, 3, n)) for name in MATRIX_FIELDS})
    arrays.update({name: np.zeros(n) for name in SCALAR_FIELDS})
    arrays.update(
        position_collection=position,
        director_collection=directors,
        radius=radius,
        mass_second_moment_of_inertia=J,
        inv_mass_second_moment_of_inertia=J_inv,
        shear_matrix=S,
        bend_matrix=B,
        density=density_arr,
        volume=volume,
        mass=mass,
        rest_lengths=rest_lengths,
        rest_voronoi_lengths=0.5 * (wrapped[1:] + wrapped[:-1]),
        rest_sigma=rest_sigma,
        rest_kappa=rest_kappa,
    )
    return arrays, (E, G, ALPHA_C)


def add_ring_rod(engine, rod, i: int, array_fields) -> None:
    """Add ring rod ``rod`` to ``engine`` as its padded open rod (index ``i``), with every array
    of ``array_fields`` copied over, then derive the state PyElastica's memory block derives:
    geometry and strains, and rest_sigma/rest_kappa from them where the script left them zero.
    """
    n = rod.n_elems

    def padded(name):
        return np.ascontiguousarray(np.asarray(getattr(rod, name))[..., padded_index(name, n)])

    E, G, alpha_c = rod._moduli
    radius0 = np.sqrt(padded("volume") / np.pi / padded("rest_lengths"))
    engine.add_rod(
        padded("position_collection"),
        padded("director_collection"),
        radius0,
        padded("density"),
        E,
        G,
        alpha_c,
        padded("rest_sigma"),
        padded("rest_kappa"),
        padded("shear_matrix"),
        padded("bend_matrix"),
        f"rod {i}",
    )
    for name in array_fields:
        engine.view(i, name)[...] = padded(name)
    sigma, kappa = _initial_strains(
        padded("position_collection"),
        padded("director_collection"),
        padded("rest_lengths"),
        padded("rest_voronoi_lengths"),
    )
    for rest, now in (("rest_sigma", sigma), ("rest_kappa", kappa)):
        if np.count_nonzero(getattr(rod, rest)) == 0:
            # the real entries, then the ghosts from them (PyElastica's memory block)
            engine.view(i, rest)[...] = now[..., padded_index(rest, n) + 1]
    engine.recompute_geometry()


def ring_views(engine, i: int, n: int, array_fields) -> dict:
    """The ring rod's arrays: the real entries of the padded engine rod's views."""
    return {name: engine.view(i, name)[..., real_slice(n)] for name in array_fields}


def check_ring_operators(sim, systems) -> None:
    """NotImplementedError naming the first operator attached to a ring rod that the padded
    storage does not support: only GravityForces, Python forcings, AnalyticalLinearDamper and
    callbacks act on a ring rod (the others index nodes/elements of an open rod). ``systems``
    are the collection's systems in append order (rods and rigid bodies)."""

    def is_ring(i) -> bool:
        return bool(getattr(systems[i], "ring_rod_flag", False))

    def refuse(what, i):
        raise unsupported(
            f"softkoop.elastica: {what} on ring rod {i} is not supported (on ring rods: "
            "GravityForces, NoForces subclasses written in Python, OneEndFixedBC, "
            "FixedConstraint, GeneralConstraint, FreeBC, AnalyticalLinearDamper, callbacks)"
        )

    for kind, proxy in sim._synchronize:
        if kind == "forcing":
            cls = getattr(proxy, "cls", None)
            if cls is not None and is_ring(proxy.sys_idx):
                builtin = next((b for b in frc.BUILTIN_FORCINGS if issubclass(cls, b)), None)
                if builtin not in (None, frc.GravityForces):
                    refuse(cls.__name__, proxy.sys_idx)
        else:
            for i in proxy.sys_idx:
                if is_ring(i):
                    refuse(f"{kind} {proxy.cls.__name__}", i)
    for proxy in sim._constraint_list:
        if is_ring(proxy.sys_idx) and proxy.cls not in _RING_CONSTRAINTS:
            refuse(f"boundary condition {getattr(proxy.cls, '__name__', proxy.cls)}", proxy.sys_idx)
    for proxy in sim._damper_list:
        if not is_ring(proxy.sys_idx):
            continue
        rod = systems[proxy.sys_idx]
        if proxy.cls is not dmp.AnalyticalLinearDamper:
            refuse(proxy.cls.__name__, proxy.sys_idx)
        # The legacy protocol's rotational factor uses the element mass, which on the padded
        # open rod is the mean of two node masses; on a ring it is the node's own mass. They
        # agree when the node masses do (a uniform ring: to round-off, from its edge lengths).
        legacy = proxy.kwargs.get("damping_constant") is not None
        if legacy and not np.allclose(rod.mass, rod.mass[0], rtol=1e-12, atol=0.0):
            refuse(
                "AnalyticalLinearDamper(damping_constant=...) with unequal node masses",
                proxy.sys_idx,
            )


def constraint_indices(inst, pos_idx, dir_idx, n: int, i: int):
    """A ring constraint's node and element indices on the padded engine rod (k -> k mod n + 1).

    OneEndFixedBC holds node 0 and element 0 with the data its indices select (PyElastica); on a
    ring that is a FixedConstraint of node 0 and element 0 when the indices select them (the
    upstream ring example's use), and refused otherwise."""
    if type(inst) is bc.OneEndFixedBC:
        if [int(k) % n for k in pos_idx[:1]] != [0] or [int(k) % n for k in dir_idx[:1]] != [0]:
            raise unsupported(
                f"softkoop.elastica: OneEndFixedBC on ring rod {i} with data of other than node "
                "0 / element 0 is not supported; pass constrained_position_idx=(0,), "
                "constrained_director_idx=(0,)"
            )
        pos_idx, dir_idx = (0,), (0,)
    return [int(k) % n + 1 for k in pos_idx], [int(k) % n + 1 for k in dir_idx]
