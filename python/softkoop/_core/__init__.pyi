"""
softkoop compiled core: Cosserat rods, Koopman identification, dense-form MPC.
"""
from __future__ import annotations
from . import linalg
from . import rod
from . import elastica
from . import koopman
from . import deep
from . import control
__all__: list[str] = ['Interrupted', 'NotPositiveDefiniteError', 'SimulationDiverged', 'SolverError', 'control', 'deep', 'elastica', 'koopman', 'linalg', 'rod']
class SimulationDiverged(RuntimeError):
    """
    The simulation produced non-finite state. Attributes: step, time, rod.
    """
class SolverError(RuntimeError):
    """
    A numerical solver failed (factorisation breakdown, no convergence).
    """
class NotPositiveDefiniteError(ValueError):
    """
    A matrix that must be symmetric positive definite is not.
    """
class Interrupted(RuntimeError):
    """
    A long computation was stopped by its callback.
    """
__version__: str = '0.1.0'
