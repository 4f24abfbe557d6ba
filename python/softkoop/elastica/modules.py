"""``elastica.modules`` layout: ``from softkoop.elastica.modules import BaseSystemCollection, ...``."""

from ._system import (
    BaseSystemCollection,
    CallBacks,
    Connections,
    Constraints,
    Contact,
    Damping,
    Forcing,
)

__all__ = [
    "BaseSystemCollection",
    "Constraints",
    "Forcing",
    "Damping",
    "Connections",
    "CallBacks",
    "Contact",
]

# An (empty) package path: importing one of PyElastica's submodules of this module then reaches
# softkoop.elastica's missing-module finder, which raises NotImplementedError naming it.
__path__: list = []
