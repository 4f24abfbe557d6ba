"""``elastica.external_forces`` layout: ``from softkoop.elastica.external_forces import ...``."""

from ._forces import (
    EndpointForces,
    EndpointForcesSinusoidal,
    GravityForces,
    MuscleTorques,
    NoForces,
    UniformForces,
    UniformTorques,
)
from ._unsupported import missing_names

__all__ = [
    "NoForces",
    "GravityForces",
    "EndpointForces",
    "UniformTorques",
    "UniformForces",
    "MuscleTorques",
    "EndpointForcesSinusoidal",
]
__getattr__ = missing_names(
    "softkoop.elastica.external_forces",
    {
        "inplace_addition": "PyElastica's numba kernel",
        "inplace_subtraction": "PyElastica's numba kernel",
    },
)
