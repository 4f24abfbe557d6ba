"""Sparse factorisations from SuiteSparse: SPQR least squares and CHOLMOD Cholesky.

Both accept dense numpy arrays or scipy.sparse matrices. They are the primitives the EDMD
solvers (rank-revealing QR path) and the sparse MPC formulation build on.

>>> import numpy as np, softkoop.linalg as sl
>>> A = np.random.default_rng(0).normal(size=(50, 5)); b = A @ np.arange(5.0)
>>> res = sl.lstsq(A, b)
>>> res.rank, np.allclose(res.x, np.arange(5.0))
(5, True)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from softkoop import _core
from softkoop._validation import as_array, check_symmetric

__all__ = ["LstsqResult", "lstsq", "CholeskyFactor", "cholesky"]


class LstsqResult(NamedTuple):
    """Solution of ``min ||A x - b||``."""

    x: np.ndarray  #: (n,) or (n, k) solution (a basic solution if A is rank deficient)
    rank: int  #: numerical rank estimated by SPQR
    tol: float  #: column-norm tolerance SPQR used to decide the rank


def _is_sparse(a) -> bool:
    try:
        import scipy.sparse as sp
    except ImportError:  # pragma: no cover - scipy is a dependency
        return False
    return sp.issparse(a)


def _csc_parts(a, name: str):
    import scipy.sparse as sp

    csc = sp.csc_matrix(a, dtype=np.float64)
    csc.sum_duplicates()
    csc.sort_indices()
    data = as_array(csc.data, name, ndim=1)
    return (
        csc.shape,
        np.ascontiguousarray(csc.indptr, dtype=np.int64),
        np.ascontiguousarray(csc.indices, dtype=np.int64),
        data,
    )


def _rhs(b, rows: int, name: str = "b"):
    arr = as_array(b, name, ndim=(1, 2))
    vector = arr.ndim == 1
    arr2 = arr.reshape(-1, 1) if vector else arr
    if arr2.shape[0] != rows:
        raise ValueError(f"{name}: expected {rows} rows to match A, got shape {arr.shape}")
    return arr2, vector


def lstsq(A, b, tol: float | None = None) -> LstsqResult:
    """Rank-revealing least squares ``min ||A x - b||`` by SuiteSparseQR.

    Parameters
    ----------
    A : (m, n) array_like or scipy.sparse matrix
    b : (m,) or (m, k) array_like
    tol : float, optional
        Columns with norm below ``tol`` during the factorisation count as dependent.
        Default: SPQR's ``20 (m + n) eps max_j ||A[:, j]||``.

    The rank is reported; for rank-deficient A the solution is a basic solution (minimal
    support), not numpy's minimum-norm one, but it attains the same residual. A matrix without
    non-zero entries has rank 0 and the solution x = 0.
    """
    t = -2.0 if tol is None else float(tol)
    if tol is not None and not (np.isfinite(t) and t >= 0):
        raise ValueError(f"tol: must be a finite number >= 0, got {tol}")
    if _is_sparse(A):
        (m, n), indptr, indices, data = _csc_parts(A, "A")
        rhs, vector = _rhs(b, m)
        x, rank, used = _core.linalg.sparse_qr_lstsq_csc(m, n, indptr, indices, data, rhs, t)
    else:
        a = as_array(A, "A", ndim=2)
        if a.shape[0] == 0 or a.shape[1] == 0:
            raise ValueError(f"A: must have at least one row and one column, got shape {a.shape}")
        rhs, vector = _rhs(b, a.shape[0])
        x, rank, used = _core.linalg.sparse_qr_lstsq_dense(a, rhs, t)
    return LstsqResult(x[:, 0] if vector else x, int(rank), float(used))


class CholeskyFactor:
    """Sparse symmetric factorisation by CHOLMOD.

    Parameters
    ----------
    A : (n, n) array_like or scipy.sparse matrix, symmetric
    kind : {"llt", "ldlt"}
        ``"llt"`` needs A positive definite (NotPositiveDefiniteError, a ValueError, if not);
        ``"ldlt"`` also factors symmetric quasi-definite matrices such as KKT systems.
    check_symmetry : bool
        Verify symmetry first (CHOLMOD reads only the lower triangle, so an asymmetric input
        would otherwise be factored silently as a different matrix).
    """

    def __init__(self, A, kind: str = "llt", *, check_symmetry: bool = True):
        kinds = {
            "llt": _core.linalg.CholeskyFactor.Kind.LLT,
            "ldlt": _core.linalg.CholeskyFactor.Kind.LDLT,
        }
        if kind not in kinds:
            raise ValueError(f"kind: expected 'llt' or 'ldlt', got {kind!r}")
        self.kind = kind
        shape, indptr, indices, data = self._parts(A, check_symmetry)
        self.n = shape[0]
        self._pattern = (indptr, indices)
        self._factor = _core.linalg.CholeskyFactor(self.n, indptr, indices, data, kinds[kind])

    @staticmethod
    def _parts(A, check_symmetry: bool):
        import scipy.sparse as sp

        if _is_sparse(A):
            if A.shape[0] != A.shape[1]:
                raise ValueError(f"A: expected a square matrix, got shape {A.shape}")
            if check_symmetry:
                diff = abs(A - A.T)
                asym = diff.max() if diff.nnz else 0.0
                scale = max(1.0, abs(A).max() if A.nnz else 1.0)
                if asym > 1e-10 * scale:
                    raise ValueError(f"A: matrix is not symmetric (max |A - A^T| = {asym:.3g})")
            return _csc_parts(sp.tril(A, format="csc"), "A")
        a = as_array(A, "A", ndim=2)
        if a.shape[0] != a.shape[1] or a.shape[0] == 0:
            raise ValueError(f"A: expected a non-empty square matrix, got shape {a.shape}")
        if check_symmetry:
            check_symmetric(a, "A")
        return _csc_parts(sp.csc_matrix(np.tril(a)), "A")

    def refactorize(self, A) -> "CholeskyFactor":
        """Factorise a new matrix with the same sparsity pattern, reusing the analysis.

        If it raises (e.g. NotPositiveDefiniteError), the object holds no usable factor:
        :meth:`solve` and :meth:`logdet` raise ValueError until a later refactorize succeeds.
        """
        shape, indptr, indices, data = self._parts(A, True)
        if shape[0] != self.n:
            raise ValueError(f"A: expected shape ({self.n}, {self.n}), got {shape}")
        self._factor.refactorize(indptr, indices, data)
        return self

    def solve(self, b) -> np.ndarray:
        """Solve ``A x = b``; b is (n,) or (n, k)."""
        rhs, vector = _rhs(b, self.n)
        x = self._factor.solve(rhs)
        return x[:, 0] if vector else x

    def logdet(self) -> float:
        """log det(A).

        Raises ValueError for an ``"ldlt"`` factor of a matrix with det(A) < 0 (an odd number of
        negative pivots), whose logarithm is not real; the message gives log|det(A)|.
        """
        return float(self._factor.log_determinant())

    def __repr__(self) -> str:
        return f"CholeskyFactor(n={self.n}, kind={self.kind!r})"


def cholesky(A, kind: str = "llt") -> CholeskyFactor:
    """Shorthand for :class:`CholeskyFactor`."""
    return CholeskyFactor(A, kind)
