"""``elastica.rod.rod_base`` layout: ``from softkoop.elastica.rod.rod_base import RodBase``."""

from .._rod import CosseratRod
from .._unsupported import missing_names

RodBase = CosseratRod

__all__ = ["RodBase"]
__getattr__ = missing_names(
    "softkoop.elastica.rod.rod_base",
    {
        "KnotTheory": "knot theory",
        "RodEnergy": "the energy mixin (the energies are CosseratRod methods)",
    },
)
