"""Exception types that are both what softkoop promises (TypeError/ValueError/RuntimeError)
and what PyElastica raises for the same misuse (it uses ``assert``), so scripts that catch
either keep working."""


class UsageTypeError(TypeError, AssertionError):
    """Wrong type passed to a simulator method (PyElastica raises AssertionError)."""


class UsageValueError(ValueError, AssertionError):
    """Out-of-range value passed to a simulator method (PyElastica raises AssertionError)."""


class FinalizeError(RuntimeError, AssertionError):
    """Simulator used in the wrong life-cycle phase (e.g. finalize() twice)."""
