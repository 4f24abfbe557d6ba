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
__all__: list[str] = ['Interrupted', 'NotPositiveDefiniteError', 'SimulationDiverged', 'SolverError', 'control', 'cpu_isa', 'deep', 'elastica', 'isa', 'koopman', 'linalg', 'rod']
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
def cpu_isa() -> str:
    """
    Widest instruction set of this CPU the kernels are built for: 'baseline', 'avx2' (AVX2 + FMA) or 'avx512' (AVX-512 F/DQ/VL/BW).
    """
def isa(family: str = 'rollout') -> str:
    """
    Instruction set a kernel family ('rod', 'deep', 'gram' or 'rollout') runs on: the CPU's, capped by the environment variable SOFTKOOP_ISA (baseline | avx2 | avx512 | auto) and, for 'rod' and 'deep', by their aliases SOFTKOOP_ROD_ISA / SOFTKOOP_DEEP_ISA. The rod engine may use a narrower build on short rods (softkoop/rod/isa.hpp).
    """
__version__: str = '0.1.0'
