"""
Sparse factorisations (SuiteSparse).
"""
from __future__ import annotations
import numpy
import numpy.typing
import typing
__all__: list[str] = ['CholeskyFactor', 'sparse_qr_lstsq_csc', 'sparse_qr_lstsq_dense']
class CholeskyFactor:
    """
    CHOLMOD sparse LLᵀ / LDLᵀ factor of a symmetric matrix (lower triangle read).
    """
    class Kind:
        """
        Members:
        
          LLT
        
          LDLT
        """
        LDLT: typing.ClassVar[CholeskyFactor.Kind]
        LLT: typing.ClassVar[CholeskyFactor.Kind]
        __members__: typing.ClassVar[dict[str, CholeskyFactor.Kind]]
        @typing.overload
        def __eq__(self, other: CholeskyFactor.Kind) -> bool:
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
        def __ne__(self, other: CholeskyFactor.Kind) -> bool:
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
    def __init__(self, n: typing.SupportsInt | typing.SupportsIndex, indptr: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], indices: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], data: numpy.ndarray, kind: CholeskyFactor.Kind = ...) -> None:
        ...
    def log_determinant(self) -> float:
        ...
    def refactorize(self, indptr: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], indices: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], data: numpy.ndarray) -> None:
        """
        Factorise a new matrix with the same sparsity pattern.
        """
    def solve(self, b: numpy.ndarray) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        Solve A X = B for a (n, k) float64 B.
        """
    @property
    def kind(self) -> CholeskyFactor.Kind:
        ...
    @property
    def n(self) -> int:
        ...
def sparse_qr_lstsq_csc(rows: typing.SupportsInt | typing.SupportsIndex, cols: typing.SupportsInt | typing.SupportsIndex, indptr: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], indices: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], data: numpy.ndarray, B: numpy.ndarray, tol: typing.SupportsFloat | typing.SupportsIndex = -2.0) -> tuple:
    """
    Rank-revealing least squares with SuiteSparseQR on a CSC matrix.
    Returns (X (n, k), rank, tol_used).
    """
def sparse_qr_lstsq_dense(A: numpy.ndarray, B: numpy.ndarray, tol: typing.SupportsFloat | typing.SupportsIndex = -2.0) -> tuple:
    """
    Rank-revealing least squares with SuiteSparseQR on a dense (m, n) A and (m, k) B.
    Returns (X (n, k), rank, tol_used).
    """
