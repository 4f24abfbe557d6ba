"""``elastica.rigidbody`` layout: ``from softkoop.elastica.rigidbody import Cylinder, Sphere`` (free, or
held in place by a FixedConstraint; see docs/elastica.md, "Contact")."""

from ._rigid_bodies import Cylinder, Sphere
from ._unsupported import missing_names

__all__ = ["Cylinder", "Sphere"]
__getattr__ = missing_names(
    "softkoop.elastica.rigidbody",
    {"RigidBodyBase": "rigid bodies (base class)"},
)

# An (empty) package path: importing one of PyElastica's submodules of this module then reaches
# softkoop.elastica's missing-module finder, which raises NotImplementedError naming it.
__path__: list = []
