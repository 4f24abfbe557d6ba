"""``elastica.rod`` layout: ``from softkoop.elastica.rod.cosserat_rod import CosseratRod`` and
``from softkoop.elastica.rod.rod_base import RodBase`` (the other PyElastica rod modules raise
NotImplementedError naming them; see docs/elastica.md)."""

from .._rod import CosseratRod

RodBase = CosseratRod

__all__ = ["RodBase"]
