"""``elastica.dissipation`` layout: ``from softkoop.elastica.dissipation import ...``."""

from collections.abc import Callable
from typing import TypeAlias

from ._damping import (
    AnalyticalLinearDamper,
    DamperBase,
    LaplaceDissipationFilter,
    RayleighDissipation,
)
from ._unsupported import missing_names
from .typing import RodType

DampenType: TypeAlias = Callable[[RodType], None]  # PyElastica's alias

__all__ = [
    "DampenType",
    "DamperBase",
    "AnalyticalLinearDamper",
    "LaplaceDissipationFilter",
    "RayleighDissipation",
]
__getattr__ = missing_names(
    "softkoop.elastica.dissipation", {"nb_filter_rate": "the Laplace filter's numba kernel"}
)
