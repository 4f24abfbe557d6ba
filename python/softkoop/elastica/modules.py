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
