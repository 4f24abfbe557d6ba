"""
Dense QP (dual active set), condensed and sparse MPC, DARE/LQR.
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['CondensedMPC', 'DenseQP', 'MPCController', 'QPMethod', 'QPResult', 'QPStatus', 'SparseMPC', 'condense', 'condense_ltv', 'is_stabilizable', 'solve_dare']
class QPStatus:
    """
    Members:
    
      solved
    
      infeasible
    
      iteration_limit
    """
    __members__: typing.ClassVar[dict[str, QPStatus]]
    infeasible: typing.ClassVar[QPStatus]
    iteration_limit: typing.ClassVar[QPStatus]
    solved: typing.ClassVar[QPStatus]
    @typing.overload
    def __eq__(self, other: QPStatus) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: QPStatus) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class QPMethod:
    """
    Members:
    
      dual_active_set
    
      primal_dual
    """
    __members__: typing.ClassVar[dict[str, QPMethod]]
    dual_active_set: typing.ClassVar[QPMethod]
    primal_dual: typing.ClassVar[QPMethod]
    @typing.overload
    def __eq__(self, other: QPMethod) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: QPMethod) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class QPResult:
    """
    Solution of a QP: x, signed multipliers, status, KKT.
    """
    @property
    def active(self) -> list:
        ...
    @property
    def fallback(self) -> bool:
        ...
    @property
    def iterations(self) -> int:
        ...
    @property
    def kkt(self) -> dict:
        ...
    @property
    def multipliers(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def objective(self) -> float:
        ...
    @property
    def status(self) -> QPStatus:
        ...
    @property
    def x(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
class DenseQP:
    """
    min ½xᵀHx + fᵀx s.t. lower ≤ Gx ≤ upper; H, G fixed, factorised once.
    """
    def __init__(self, H: numpy.ndarray, G: numpy.ndarray, max_iter: typing.SupportsInt | typing.SupportsIndex = 2000, primal_tol: typing.SupportsFloat | typing.SupportsIndex = 1e-10, method: QPMethod = ...) -> None:
        ...
    def solve(self, f: numpy.ndarray, lower: numpy.ndarray, upper: numpy.ndarray, warm_start: collections.abc.Sequence[tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]] = []) -> QPResult:
        ...
    def unconstrained(self, f: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def n(self) -> int:
        ...
    @property
    def n_constraints(self) -> int:
        ...
class CondensedMPC:
    """
    Condensed MPC data (H, M1, M2, M3, G, bounds).
    """
    def bounds(self, z0: numpy.ndarray, u_prev: numpy.ndarray, has_u_prev: bool) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]]:
        ...
    def linear_term(self, z0: numpy.ndarray, reference: numpy.ndarray, u_prev: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def G(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def H(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def M1(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def M2(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def M3(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def horizon(self) -> int:
        ...
    @property
    def lower0(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def rows_per_stage(self) -> int:
        ...
    @property
    def upper0(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
class MPCController:
    """
    Receding-horizon dense MPC with warm start.
    """
    def __init__(self, problem: CondensedMPC, max_iter: typing.SupportsInt | typing.SupportsIndex = 2000, primal_tol: typing.SupportsFloat | typing.SupportsIndex = 1e-10) -> None:
        ...
    def reset(self) -> None:
        ...
    def run_receding_horizon(self, A_plant: numpy.ndarray, B_plant: numpy.ndarray, z0: numpy.ndarray, references: numpy.ndarray, u_prev: numpy.ndarray, has_u_prev: bool, steps: typing.SupportsInt | typing.SupportsIndex, disturbance: typing.Any = None) -> dict:
        """
        Pure C++ closed loop on a linear plant; returns per-step QP data and timings.
        """
    def solve(self, z0: numpy.ndarray, reference: numpy.ndarray, u_prev: numpy.ndarray, has_u_prev: bool, warm_start: bool = True) -> QPResult:
        ...
    @property
    def f(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def lower(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def upper(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
class SparseMPC:
    """
    Non-condensed MPC: interior point on CHOLMOD LDLᵀ.
    """
    def __init__(self, A: numpy.ndarray, B: numpy.ndarray, C: numpy.ndarray, Q: numpy.ndarray, Q_terminal: numpy.ndarray, R: numpy.ndarray, R_delta: typing.Any = None, u_min: typing.Any = None, u_max: typing.Any = None, du_max: typing.Any = None, E: typing.Any = None, F: typing.Any = None, b: typing.Any = None, horizon: typing.SupportsInt | typing.SupportsIndex = 25, tol: typing.SupportsFloat | typing.SupportsIndex = 1e-10, max_iter: typing.SupportsInt | typing.SupportsIndex = 100) -> None:
        ...
    def solve(self, z0: numpy.ndarray, reference: numpy.ndarray, u_prev: numpy.ndarray, has_u_prev: bool) -> dict:
        ...
    @property
    def kkt_size(self) -> int:
        ...
def condense(A: numpy.ndarray, B: numpy.ndarray, C: numpy.ndarray, Q: numpy.ndarray, Q_terminal: numpy.ndarray, R: numpy.ndarray, R_delta: typing.Any = None, u_min: typing.Any = None, u_max: typing.Any = None, du_max: typing.Any = None, E: typing.Any = None, F: typing.Any = None, b: typing.Any = None, horizon: typing.SupportsInt | typing.SupportsIndex = 25) -> CondensedMPC:
    """
    Build the condensed MPC problem (scaled coordinates); see condensed.hpp.
    """
def condense_ltv(A: numpy.ndarray, B: numpy.ndarray, c: numpy.ndarray, C: numpy.ndarray, y0: numpy.ndarray, z0: numpy.ndarray) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]]:
    """
    LTV condensing: A (T N, N), B (T N, m), c (N, T), C ((T+1) p, N), y0 (p, T+1), z0 (N,) -> (Gamma (p T, m T), free (p T,)); see condensed_ltv.hpp.
    """
def is_stabilizable(A: numpy.ndarray, B: numpy.ndarray, tol: typing.SupportsFloat | typing.SupportsIndex = 1e-09) -> bool:
    ...
def solve_dare(A: numpy.ndarray, B: numpy.ndarray, Q: numpy.ndarray, R: numpy.ndarray, check_stabilizable: bool = True, compute_radius: bool = False, max_iter: typing.SupportsInt | typing.SupportsIndex = 100, tol: typing.SupportsFloat | typing.SupportsIndex = 1e-13) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], int, float, float]:
    """
    DARE by doubling; returns (P, K, iterations, residual, closed_loop_radius).
    """
