"""``elastica.boundary_conditions`` layout: ``from softkoop.elastica.boundary_conditions import
...``."""

from ._constraints import (
    ConstraintBase,
    FixedConstraint,
    FreeBC,
    GeneralConstraint,
    HelicalBucklingBC,
    OneEndFixedBC,
)
from .typing import ConstrainingIndex

__all__ = [
    "ConstraintBase",
    "FreeBC",
    "OneEndFixedBC",
    "FixedConstraint",
    "GeneralConstraint",
    "HelicalBucklingBC",
    "ConstrainingIndex",
]
