"""``elastica.joint`` layout: ``from softkoop.elastica.joint import ...``."""

from ._joints import ConnectionBase, FixedJoint, FreeJoint, HingeJoint
from .typing import ConnectionIndex

BallJoint = SphericalJoint = FreeJoint  # PyElastica aliases

__all__ = [
    "ConnectionBase",
    "FreeJoint",
    "HingeJoint",
    "FixedJoint",
    "BallJoint",
    "SphericalJoint",
    "ConnectionIndex",
]
