"""``elastica.surface`` layout: ``from softkoop.elastica.surface import Plane``."""

from ._surfaces import Plane

__all__ = ["Plane"]
