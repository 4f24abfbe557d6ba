"""``elastica.surface`` layout: ``from softkoop.elastica.surface import Plane``."""

from ._surfaces import Plane

__all__ = ["Plane"]

# An (empty) package path: importing one of PyElastica's submodules of this module then reaches
# softkoop.elastica's missing-module finder, which raises NotImplementedError naming it.
__path__: list = []
