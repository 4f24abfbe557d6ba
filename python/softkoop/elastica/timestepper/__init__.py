"""``elastica.timestepper`` layout: ``from softkoop.elastica.timestepper import integrate,
extend_stepper_interface`` and ``...timestepper.symplectic_steppers import PositionVerlet``."""

from .._timestepper import PEFRL, PositionVerlet, extend_stepper_interface, integrate
from .._unsupported import missing_names

__all__ = ["integrate", "extend_stepper_interface", "PositionVerlet", "PEFRL"]
__getattr__ = missing_names(
    "softkoop.elastica.timestepper",
    {
        "StepperProtocol": "PyElastica's stepper protocol class",
        "is_system_a_collection": "PyElastica's system-type helper",
    },
)
