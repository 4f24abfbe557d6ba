"""PyElastica names outside the C++ engine's scope. They exist so that a script fails with a
NotImplementedError naming the feature instead of an AttributeError or, worse, running with
different physics."""

from __future__ import annotations

from ._errors import DOCS_PAGE, unsupported


def missing_names(module: str, names: dict[str, str]):
    """A module-level ``__getattr__`` for ``module``: each PyElastica name in ``names`` (name ->
    what it is) raises NotImplementedError naming it; any other name an AttributeError."""

    def __getattr__(name: str):
        if name in names:
            raise unsupported(
                f"softkoop.elastica: {module}.{name} ({names[name]}) is not supported by the C++ "
                f"engine; see the supported list in {DOCS_PAGE}, or run this script with "
                "pyelastica"
            )
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__


def _make(name: str, what: str):
    def __init__(self, *args, **kwargs):
        raise unsupported(
            f"softkoop.elastica: {name} ({what}) is not supported by the C++ engine; run this "
            "script with pyelastica (`import elastica as ea`) or remove it (supported list: "
            f"{DOCS_PAGE})"
        )

    return type(name, (), {"__init__": __init__, "__doc__": f"Not supported: {what}."})


_CLASSES = {
    "RigidBodyBase": "user-defined rigid bodies (Cylinder and Sphere are supported)",
}

globals().update({n: _make(n, w) for n, w in _CLASSES.items()})


__all__ = [*_CLASSES]
