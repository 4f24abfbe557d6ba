"""``elastica.rigidbody`` layout: ``from softkoop.elastica.rigidbody import Cylinder`` (held in
place by a FixedConstraint; see docs/elastica.md, "Contact")."""

from ._rigid_bodies import Cylinder
from ._unsupported import missing_names

__all__ = ["Cylinder"]
__getattr__ = missing_names(
    "softkoop.elastica.rigidbody",
    {"Sphere": "rigid bodies", "RigidBodyBase": "rigid bodies"},
)
