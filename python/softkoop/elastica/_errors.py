"""Exception types that are both what softkoop promises (TypeError/ValueError/RuntimeError)
and what PyElastica raises for the same misuse (it uses ``assert``), so scripts that catch
either keep working."""

DOCS_PAGE = "docs/elastica.md, section 'Supported subset'"


class UsageTypeError(TypeError, AssertionError):
    """Wrong type passed to a simulator method (PyElastica raises AssertionError)."""


class UsageValueError(ValueError, AssertionError):
    """Out-of-range value passed to a simulator method (PyElastica raises AssertionError)."""


class FinalizeError(RuntimeError, AssertionError):
    """Simulator used in the wrong life-cycle phase (e.g. finalize() twice)."""


def unsupported(message: str) -> NotImplementedError:
    """NotImplementedError for a PyElastica feature outside the engine, pointing at the docs'
    supported list."""
    if DOCS_PAGE not in message:
        message = f"{message} (supported list: {DOCS_PAGE})"
    return NotImplementedError(message)
