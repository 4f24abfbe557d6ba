"""PyElastica 1.0.0 modules outside softkoop.elastica's layout: importing one (``import
softkoop.elastica.transformations``, ``from softkoop.elastica.rod.knot_theory import ...``)
raises NotImplementedError naming it, instead of ModuleNotFoundError, so that a script ported
by changing its imports says what to change."""

from __future__ import annotations

import importlib.abc
import sys

from ._errors import unsupported

_PREFIX = "softkoop.elastica."

# PyElastica 1.0.0 module (below ``elastica.``) -> what it holds.
MISSING_MODULES = {
    "_calculus": "numba calculus kernels",
    "_contact_functions": "numba contact kernels",
    "_linalg": "numba linear-algebra kernels",
    "_rotations": "numba rotation kernels (get_relative_rotation_two_systems is top level)",
    "_synchronize_periodic_boundary": "memory-block periodic boundaries",
    "contact_utils": "numba contact utilities",
    "experimental": "experimental modules",
    "experimental.interaction": "experimental interactions",
    "interaction": "the deprecated interaction module",
    "memory_block": "PyElastica's memory blocks",
    "memory_block.memory_block_rigid_body": "PyElastica's memory blocks",
    "memory_block.memory_block_rod": "PyElastica's memory blocks",
    "memory_block.protocol": "PyElastica's memory blocks",
    "memory_block.utils": "PyElastica's memory blocks",
    "modules.base_system": "BaseSystemCollection (import it from softkoop.elastica.modules)",
    "modules.callbacks": "CallBacks (import it from softkoop.elastica.modules)",
    "modules.connections": "Connections (import it from softkoop.elastica.modules)",
    "modules.constraints": "Constraints (import it from softkoop.elastica.modules)",
    "modules.contact": "Contact (import it from softkoop.elastica.modules)",
    "modules.damping": "Damping (import it from softkoop.elastica.modules)",
    "modules.forcing": "Forcing (import it from softkoop.elastica.modules)",
    "modules.memory_block": "PyElastica's memory blocks",
    "modules.operator_group": "PyElastica's operator groups",
    "modules.protocol": "PyElastica's module protocols",
    "reset_functions_for_block_structure": "memory-block ghost resets",
    "reset_functions_for_block_structure._reset_ghost_vector_or_scalar": "memory-block ghost resets",
    "rigidbody.cylinder": "Cylinder (import it from softkoop.elastica.rigidbody)",
    "rigidbody.data_structures": "PyElastica's rigid-body numba state",
    "rigidbody.rigid_body_base": "user rigid bodies",
    "rigidbody.sphere": "Sphere (import it from softkoop.elastica.rigidbody)",
    "rod.data_structures": "PyElastica's rod numba state",
    "rod.energy": "the RodEnergy mixin (the energies are CosseratRod methods)",
    "rod.factory_function": "PyElastica's rod allocation",
    "rod.knot_theory": "knot theory",
    "surface.plane": "Plane (import it from softkoop.elastica.surface)",
    "systems": "PyElastica's system protocols",
    "systems.protocol": "PyElastica's system protocols",
    "timestepper.protocol": "PyElastica's stepper protocols",
    "transformations": "numba transformation kernels",
    "version": "PyElastica's version string",
}


class _MissingModuleFinder(importlib.abc.MetaPathFinder):
    """Last finder on sys.meta_path: consulted only when no real module was found."""

    def find_spec(self, fullname, path=None, target=None):
        name = fullname[len(_PREFIX) :] if fullname.startswith(_PREFIX) else None
        if name in MISSING_MODULES:
            raise unsupported(
                f"softkoop.elastica: module {fullname} (PyElastica's elastica.{name}: "
                f"{MISSING_MODULES[name]}) is not part of softkoop's PyElastica layout"
            )
        return None


def install() -> None:
    """Append the finder to sys.meta_path (once)."""
    if not any(isinstance(f, _MissingModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(_MissingModuleFinder())
