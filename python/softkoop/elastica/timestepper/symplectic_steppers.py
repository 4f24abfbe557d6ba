"""``elastica.timestepper.symplectic_steppers`` layout."""

from .._timestepper import PEFRL, PositionVerlet
from .._unsupported import missing_names

__all__ = ["PositionVerlet", "PEFRL"]
__getattr__ = missing_names(
    "softkoop.elastica.timestepper.symplectic_steppers",
    {"SymplecticStepperMixin": "PyElastica's Python stepper base class"},
)
