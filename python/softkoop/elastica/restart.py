"""``elastica.restart`` layout: ``from softkoop.elastica.restart import save_state, load_state``."""

from itertools import groupby

from ._restart import load_state, save_state


def all_equal(iterable) -> bool:
    """True when every element of ``iterable`` equals the others (PyElastica's utility)."""
    groups = groupby(iterable)
    return next(groups, True) and not next(groups, False)


__all__ = ["save_state", "load_state", "all_equal"]
