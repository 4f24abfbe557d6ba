"""``elastica.restart`` layout: ``from softkoop.elastica.restart import save_state, load_state``."""

from ._restart import load_state, save_state

__all__ = ["save_state", "load_state"]
