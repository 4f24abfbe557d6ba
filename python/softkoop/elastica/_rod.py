"""`CosseratRod`: the PyElastica 1.0.0 rod description and its live attribute views.

Before `finalize()` a rod holds plain numpy arrays computed exactly as PyElastica 1.0.0's
``allocate`` does (docs/theory/rod.md §2), so scripts may read or edit them (e.g. a square cross-section's inertia and
stiffness) exactly as under PyElastica. `finalize()` copies every one of them into the C++
engine; from then on every attribute is a numpy view of the engine's state, in PyElastica's
layout: vector fields (3, N), director fields (3, 3, N) with rows d1, d2, d3. Writes to the
constant arrays (mass, inertia, shear/bend matrices, rest lengths, volume) act from the next
step, as PyElastica reads them at every step; ``radius`` is recomputed from volume and current
length as PyElastica does.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_int

from ._errors import DOCS_PAGE, unsupported
from ._rod_arrays import (
    _TOL,
    ALPHA_C,
    ARRAY_FIELDS,
    check_factory_kwargs,
    per_element,
    section_arrays,
    voronoi_average,
)
from ._rod_arrays import inverse_rotate as _inverse_rotate

_ARRAY_FIELD_SET = frozenset(ARRAY_FIELDS)
# Arrays the engine derives caches from (Engine.refresh_constants). After finalize their views
# are handed out on first access only, which tells the simulator to check them before every
# run; a script that never touches them pays nothing for the check.
CONSTANT_FIELDS = (
    "mass",
    "mass_second_moment_of_inertia",
    "inv_mass_second_moment_of_inertia",
    "shear_matrix",
    "bend_matrix",
    "rest_lengths",
    "rest_voronoi_lengths",
)
# Handed out on first access the same way: once it was, the simulator recomputes the radius
# from volume and current lengths after every run (PyElastica does so at every stage).
_LAZY_FIELDS = CONSTANT_FIELDS + ("radius",)


# PyElastica 1.0.0 CosseratRod members outside the engine's scope -> what they are.
_UNSUPPORTED_MEMBERS = {
    "compute_twist": "knot theory",
    "compute_writhe": "knot theory",
    "compute_link": "knot theory",
    "update_accelerations": "a stage of PyElastica's Python stepper; the C++ engine runs it",
    "zeroed_out_external_forces_and_torques": "a stage of PyElastica's Python stepper; the C++ engine runs it",
    "ghost_elems_idx": "memory-block ghost elements",
    "ghost_voronoi_idx": "memory-block ghost Voronoi regions",
    "periodic_boundary_nodes_idx": "memory-block periodic boundary indices",
    "periodic_boundary_elems_idx": "memory-block periodic boundary indices",
    "periodic_boundary_voronoi_idx": "memory-block periodic boundary indices",
}


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n <= _TOL:
        raise ValueError(f"CosseratRod.straight_rod: {name} must be a non-zero 3-vector, got {v}")
    return v


class CosseratRod:
    """A discrete Cosserat rod (PyElastica 1.0.0 semantics, see `straight_rod`).

    Attributes are numpy arrays in PyElastica layout: ``position_collection`` (3, n_nodes) [m],
    ``velocity_collection`` (3, n_nodes) [m/s], ``director_collection`` (3, 3, n_elems) (rows are
    d1, d2, d3 in lab components), ``omega_collection`` (3, n_elems) [rad/s, local frame],
    ``lengths``/``rest_lengths``/``radius`` (n_elems,) [m], ``mass`` (n_nodes,) [kg], and the
    other `ARRAY_FIELDS`. After the owning simulator is finalized they are live views of the C++
    state (writes go to the engine).
    """

    ring_rod_flag = False
    REQUISITE_MODULES: list = []

    def __init__(self, arrays: dict[str, np.ndarray]):
        object.__setattr__(self, "n_elems", int(arrays["rest_lengths"].shape[0]))
        object.__setattr__(self, "_engine", None)  # (engine, rod index) once compiled
        self._bind_arrays(arrays)

    def _bind_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Attach the arrays as plain attributes (fast reads in callbacks)."""
        for name, value in arrays.items():
            object.__setattr__(self, name, value)

    def _bind_engine(self, views: dict[str, np.ndarray], compiled) -> None:
        """After finalize: the engine's views replace the arrays. The constant arrays are kept
        aside until first accessed (see CONSTANT_FIELDS), the radius too; then
        ``compiled.watch_constants`` / ``watch_radius`` is set."""
        for name in _LAZY_FIELDS:
            self.__dict__.pop(name, None)
        object.__setattr__(self, "_constant_views", {n: views[n] for n in _LAZY_FIELDS})
        object.__setattr__(self, "_compiled", compiled)
        self._bind_arrays({n: v for n, v in views.items() if n not in _LAZY_FIELDS})

    def _array(self, name: str) -> np.ndarray:
        """An array by name without handing it out (no watch): for read-only internal use."""
        d = self.__dict__
        return d[name] if name in d else d["_constant_views"][name]

    def __setattr__(self, name, value):
        # Assigning a whole array writes *into* the existing (possibly engine-backed) buffer,
        # so `rod.velocity_collection = v` updates the C++ state like an in-place edit.
        if name in _ARRAY_FIELD_SET and (name in self.__dict__ or name in _LAZY_FIELDS):
            target = getattr(self, name)
            value = np.asarray(value, dtype=np.float64)
            if value.shape != target.shape:
                raise ValueError(
                    f"CosseratRod.{name}: expected shape {target.shape}, got {value.shape}"
                )
            target[...] = value
            return
        object.__setattr__(self, name, value)

    @property
    def n_nodes(self) -> int:
        return self.n_elems if self.ring_rod_flag else self.n_elems + 1

    def __repr__(self) -> str:
        return f"<softkoop.elastica.CosseratRod n_elems={self.n_elems}>"

    @classmethod
    def straight_rod(
        cls,
        n_elements,
        start,
        direction,
        normal,
        base_length,
        base_radius,
        density,
        *,
        nu=None,
        youngs_modulus,
        **kwargs,
    ) -> "CosseratRod":
        """A straight rod, exactly as PyElastica 1.0.0 ``CosseratRod.straight_rod``.

        Parameters
        ----------
        n_elements : int
            Number of elements (≥ 2).
        start, direction, normal : array_like, shape (3,)
            First node [m], rod axis (pass a unit vector: like PyElastica it is *not*
            normalised) and d1 (normalised here, must be ⟂ direction).
        base_length : float
            Rod length [m].
        base_radius, density : float or array_like (n_elements,)
            Element radius [m] and density [kg/m³].
        nu : None
            Removed in PyElastica ≥ 0.3.1; any other value raises ValueError (use the Damping
            mixin).
        youngs_modulus : float
            E [Pa].
        **kwargs
            ``shear_modulus`` (default E/3), ``position`` (3, n+1), ``directors`` (3, 3, n),
            ``rest_sigma`` (3, n), ``rest_kappa`` (3, n-1). ``poisson_ratio`` raises NameError
            as in PyElastica.
        """
        check_factory_kwargs("CosseratRod.straight_rod", nu, kwargs)
        n = positive_int(n_elements, "CosseratRod.straight_rod: n_elements")
        if n < 2:
            raise ValueError(f"CosseratRod.straight_rod: n_elements must be >= 2, got {n}")
        start = as_array(start, "CosseratRod.straight_rod: start", shape=(3,))
        direction = _unit(
            as_array(direction, "CosseratRod.straight_rod: direction", shape=(3,)), "direction"
        )
        normal = _unit(
            as_array(normal, "CosseratRod.straight_rod: normal", shape=(3,)).copy(), "normal"
        )
        L = float(base_length)
        if not np.isfinite(L) or L <= _TOL:
            raise ValueError(
                f"CosseratRod.straight_rod: base_length must be > 0, got {base_length}"
            )
        E = float(youngs_modulus)
        if not np.isfinite(E) or E <= 0.0:
            raise ValueError(
                f"CosseratRod.straight_rod: youngs_modulus must be > 0, got {youngs_modulus}"
            )
        G = kwargs.get("shear_modulus")
        if not G:  # PyElastica: `if not shear_modulus` -> E / (2 (1 + 0.5))
            G = E / (2.0 * (1.0 + 0.5))
        G = float(G)
        if not np.isfinite(G) or G <= 0.0:
            raise ValueError(f"CosseratRod.straight_rod: shear_modulus must be > 0, got {G}")

        n_nodes, n_vor = n + 1, n - 1
        position = kwargs.get("position")
        if position is None:
            end = start + direction * L
            position = np.zeros((3, n_nodes))
            for i in range(3):
                position[i] = np.linspace(start[i], end[i], n + 1)
        else:
            position = as_array(
                position, "CosseratRod.straight_rod: position", shape=(3, n_nodes)
            ).copy()
            if not np.allclose(position[:, 0], start, atol=_TOL, rtol=1e-7):
                raise ValueError(
                    f"CosseratRod.straight_rod: position[:, 0] = {position[:, 0]} differs from "
                    f"start = {start}"
                )
        diff = position[:, 1:] - position[:, :-1]
        rest_lengths = np.sqrt(np.einsum("ij,ij->j", diff, diff))
        if np.any(rest_lengths <= _TOL):
            raise ValueError("CosseratRod.straight_rod: position has coincident consecutive nodes")
        tangents = diff / rest_lengths
        normal /= np.linalg.norm(normal)

        directors = kwargs.get("directors")
        if directors is None:
            if np.max(np.abs(normal @ tangents)) > _TOL:
                raise ValueError(
                    "CosseratRod.straight_rod: normal and direction are not perpendicular "
                    f"(normal·direction = {float(normal @ tangents[:, 0]):.3g}); pass a normal ⟂ "
                    "direction"
                )
            directors = np.zeros((3, 3, n))
            directors[0] = normal[:, None]
            directors[1] = np.cross(tangents, normal[:, None], axisa=0, axisb=0, axisc=0)
            directors[2] = tangents
        else:
            directors = as_array(
                directors, "CosseratRod.straight_rod: directors", shape=(3, 3, n)
            ).copy()
        d1, d2, d3 = directors
        for name, d in (("d1", d1), ("d2", d2), ("d3", d3)):
            if not np.allclose(np.linalg.norm(d, axis=0), 1.0, rtol=1e-7, atol=_TOL):
                raise ValueError(
                    f"CosseratRod.straight_rod: {name} vector of input director matrix is not a "
                    "unit vector"
                )
        if not np.allclose(np.cross(d3, d1, axisa=0, axisb=0, axisc=0), d2, rtol=1e-7, atol=_TOL):
            raise ValueError("CosseratRod.straight_rod: d3 x d1 != d2 in the input director matrix")

        owner = "CosseratRod.straight_rod"
        radius = per_element(base_radius, n, owner, "base_radius")
        density_arr = per_element(density, n, owner, "density")
        J, J_inv, S, Be, volume = section_arrays(radius, density_arr, rest_lengths, E, G)
        alpha_c = ALPHA_C
        B = voronoi_average(Be, rest_lengths)
        mass = np.zeros(n_nodes)
        mass[:-1] += 0.5 * density_arr * volume
        mass[1:] += 0.5 * density_arr * volume

        rest_sigma = kwargs.get("rest_sigma")
        rest_sigma = (
            np.zeros((3, n))
            if rest_sigma is None
            else as_array(rest_sigma, "CosseratRod.straight_rod: rest_sigma", shape=(3, n)).copy()
        )
        rest_kappa = kwargs.get("rest_kappa")
        rest_kappa = (
            np.zeros((3, n_vor))
            if rest_kappa is None
            else as_array(
                rest_kappa, "CosseratRod.straight_rod: rest_kappa", shape=(3, n_vor)
            ).copy()
        )
        rest_voronoi_lengths = 0.5 * (rest_lengths[1:] + rest_lengths[:-1])

        # geometry and strains of the initial state (the constructor's first evaluation)
        lengths = rest_lengths + 1e-14
        tangents_now = diff / lengths
        dilatation = lengths / rest_lengths
        voronoi_dilatation = 0.5 * (lengths[1:] + lengths[:-1]) / rest_voronoi_lengths
        sigma = dilatation * np.einsum("ijk,jk->ik", directors, tangents_now)
        sigma[2] -= 1.0
        kappa = _inverse_rotate(directors) / rest_voronoi_lengths
        z3 = lambda m: np.zeros((3, m))  # noqa: E731
        arrays = dict(
            position_collection=position,
            velocity_collection=z3(n_nodes),
            acceleration_collection=z3(n_nodes),
            omega_collection=z3(n),
            alpha_collection=z3(n),
            director_collection=directors,
            radius=radius,
            mass_second_moment_of_inertia=J,
            inv_mass_second_moment_of_inertia=J_inv,
            shear_matrix=S,
            bend_matrix=B,
            density=density_arr,
            volume=volume,
            mass=mass,
            internal_forces=z3(n_nodes),
            internal_torques=z3(n),
            external_forces=z3(n_nodes),
            external_torques=z3(n),
            lengths=lengths,
            rest_lengths=rest_lengths,
            tangents=tangents_now,
            dilatation=dilatation,
            dilatation_rate=np.zeros(n),
            voronoi_dilatation=voronoi_dilatation,
            rest_voronoi_lengths=rest_voronoi_lengths,
            sigma=sigma,
            kappa=kappa,
            rest_sigma=rest_sigma,
            rest_kappa=rest_kappa,
            internal_stress=np.einsum("ijk,jk->ik", S, sigma - rest_sigma),
            internal_couple=np.einsum("ijk,jk->ik", B, kappa - rest_kappa),
        )
        # PyElastica's constructor evaluates the geometry once, which sets r = sqrt(V/(π l)).
        arrays["radius"] = np.sqrt(volume / lengths / np.pi)
        rod = cls(arrays)
        rod._moduli = (E, G, alpha_c)
        # The engine validates its rod against the construction-time geometry; edits the script
        # makes to positions/directors afterwards are copied in with every other array.
        rod._construction = (position.copy(), directors.copy())
        return rod

    # ---- diagnostics callbacks use (PyElastica ``RodEnergy``; same formulas, same order) ----
    def compute_translational_energy(self) -> np.float64:
        """Σ_i ½ m_i |v_i|² [J]."""
        v = self.velocity_collection
        return 0.5 * (self._array("mass") * np.einsum("ij, ij-> j", v, v)).sum()

    def compute_rotational_energy(self) -> np.float64:
        """Σ_k ½ ω_k·(J_k ω_k)/e_k [J] (ω in the local frame, e the dilatation)."""
        w = self.omega_collection
        J = self._array("mass_second_moment_of_inertia")
        J_omega_upon_e = np.einsum("ijk,jk->ik", J, w) / self.dilatation
        return 0.5 * np.einsum("ik,ik->k", w, J_omega_upon_e).sum()

    def compute_velocity_center_of_mass(self) -> np.ndarray:
        """Mass-weighted mean node velocity, shape (3,) [m/s]."""
        m = self._array("mass")
        mv = np.einsum("j,ij->ij", m, self.velocity_collection)
        return np.einsum("ij->i", mv) / m.sum()

    def compute_position_center_of_mass(self) -> np.ndarray:
        """Mass-weighted mean node position, shape (3,) [m]."""
        m = self._array("mass")
        mx = np.einsum("j,ij->ij", m, self.position_collection)
        return np.einsum("ij->i", mx) / m.sum()

    def compute_bending_energy(self) -> np.float64:
        """Σ_j ½ (κ−κ⁰)·B(κ−κ⁰) D̂_j [J] over the Voronoi regions."""
        dk = self.kappa - self.rest_kappa
        couple = np.einsum("ijk,jk->ik", self._array("bend_matrix"), dk)
        return 0.5 * (np.einsum("ik,ik->k", dk, couple) * self._array("rest_voronoi_lengths")).sum()

    def compute_shear_energy(self) -> np.float64:
        """Σ_k ½ (σ−σ⁰)·S(σ−σ⁰) l̂_k [J] over the elements."""
        ds = self.sigma - self.rest_sigma
        stress = np.einsum("ijk,jk->ik", self._array("shear_matrix"), ds)
        return 0.5 * (np.einsum("ik,ik->k", ds, stress) * self._array("rest_lengths")).sum()

    def __getattr__(self, name):
        # Only reached when normal lookup fails: a constant array's engine view on its first
        # access after finalize; PyElastica rod members we do not implement get a
        # NotImplementedError naming them; anything else stays an AttributeError.
        views = self.__dict__.get("_constant_views")
        if views is not None and name in views:
            compiled = self.__dict__["_compiled"]
            if name == "radius":
                compiled.watch_radius = True
                compiled.engine.update_radius()
            else:
                compiled.watch_constants = True
            # Moved, not copied, into the attributes: the view keeps the one reference the
            # engine counts (see _held_steps).
            object.__setattr__(self, name, views.pop(name))
            return self.__dict__[name]
        if name in _UNSUPPORTED_MEMBERS:
            raise unsupported(
                f"softkoop.elastica: CosseratRod.{name} ({_UNSUPPORTED_MEMBERS[name]}) is not "
                f"supported; see the supported list in {DOCS_PAGE}"
            )
        raise AttributeError(f"'CosseratRod' object has no attribute '{name}'")

    @classmethod
    def ring_rod(
        cls,
        n_elements,
        ring_center_position,
        direction,
        normal,
        base_length,
        base_radius,
        density,
        *,
        nu=None,
        youngs_modulus,
        **kwargs,
    ) -> "CosseratRod":
        """A closed ring rod, exactly as PyElastica 1.0.0 ``CosseratRod.ring_rod``.

        Parameters
        ----------
        n_elements : int
            Number of elements (>= 3); the ring has as many nodes and Voronoi regions.
        ring_center_position, direction, normal : array_like, shape (3,)
            Ring centre [m]; node i sits at L/(2π)·(cos(2πi/n) b + sin(2πi/n) direction) from
            it, b = direction × normal; normal (d1, normalised here) must be ⟂ the tangents.
        base_length : float
            Circumference [m].
        base_radius, density : float or array_like (n_elements,)
            Element radius [m] and density [kg/m³].
        nu : None
            Removed in PyElastica >= 0.3.1; any other value raises ValueError.
        youngs_modulus : float
            E [Pa].
        **kwargs
            ``shear_modulus`` (default E/3), ``position`` (3, n), ``directors`` (3, 3, n),
            ``rest_sigma`` (3, n), ``rest_kappa`` (3, n). Left zero, rest_sigma and rest_kappa
            take the initial strains at finalize, as in PyElastica.

        Notes
        -----
        Supported on a ring rod: GravityForces, Python forcings (slow path), FixedConstraint,
        GeneralConstraint, FreeBC, OneEndFixedBC at node/element 0, AnalyticalLinearDamper,
        callbacks; other operators raise NotImplementedError at finalize (docs/elastica.md).
        """
        from ._ring_rod import ring_rod_arrays

        check_factory_kwargs("CosseratRod.ring_rod", nu, kwargs)
        arrays, moduli = ring_rod_arrays(
            n_elements,
            ring_center_position,
            direction,
            normal,
            base_length,
            base_radius,
            density,
            youngs_modulus,
            kwargs,
        )
        from ._mixins import Constraints

        rod = cls(arrays)
        object.__setattr__(rod, "ring_rod_flag", True)
        # PyElastica appends to the class-wide list (so that every rod then needs Constraints);
        # here only the ring rod does.
        object.__setattr__(rod, "REQUISITE_MODULES", [Constraints])
        rod._moduli = moduli
        return rod

    def compute_internal_forces_and_torques(self, time):
        raise unsupported(
            "softkoop.elastica: CosseratRod.compute_internal_forces_and_torques is run inside "
            "the C++ engine; step the simulator with a stepper instead"
        )
