"""``elastica.contact_forces`` layout: ``from softkoop.elastica.contact_forces import ...``."""

from ._contact import (
    CylinderPlaneContact,
    NoContact,
    RodCylinderContact,
    RodPlaneContact,
    RodPlaneContactWithAnisotropicFriction,
    RodRodContact,
    RodSelfContact,
    RodSphereContact,
)
from ._rigid_bodies import Cylinder, Sphere
from ._rod import CosseratRod as RodBase
from ._surfaces import Plane
from ._unsupported import missing_names

__all__ = [
    "NoContact",
    "RodRodContact",
    "RodSelfContact",
    "RodCylinderContact",
    "RodPlaneContact",
    "RodPlaneContactWithAnisotropicFriction",
    "Plane",
    "RodSphereContact",
    "CylinderPlaneContact",
    "Cylinder",
    "Sphere",
    "RodBase",
]
__getattr__ = missing_names(
    "softkoop.elastica.contact_forces",
    {
        "common_check_systems_different": "PyElastica's contact validity helper",
        "common_check_systems_identity": "PyElastica's contact validity helper",
        "common_check_systems_validity": "PyElastica's contact validity helper",
    },
)
