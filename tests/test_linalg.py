"""softkoop.linalg against numpy/scipy on dense, sparse and rank-deficient problems."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg

import softkoop
import softkoop.linalg as sl


def random_sparse(rng, m, n, density):
    return sp.random(
        m,
        n,
        density=density,
        random_state=np.random.RandomState(rng.integers(1 << 31)),
        data_rvs=rng.standard_normal,
        format="csc",
    )


@pytest.mark.parametrize("shape", [(40, 7), (200, 30), (7, 7)])
def test_lstsq_dense_full_rank_matches_numpy(rng, shape):
    A = rng.standard_normal(shape)
    b = rng.standard_normal((shape[0], 3))
    res = sl.lstsq(A, b)
    ref = np.linalg.lstsq(A, b, rcond=None)[0]
    assert res.rank == shape[1]
    np.testing.assert_allclose(res.x, ref, rtol=1e-10, atol=1e-12)


def test_lstsq_vector_rhs_returns_vector(rng):
    A = rng.standard_normal((30, 4))
    b = rng.standard_normal(30)
    res = sl.lstsq(A, b)
    assert res.x.shape == (4,)
    np.testing.assert_allclose(res.x, np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-10)


def test_lstsq_sparse_matches_scipy(rng):
    A = random_sparse(rng, 300, 60, 0.05) + sp.eye(300, 60, format="csc")
    b = rng.standard_normal(300)
    res = sl.lstsq(A, b)
    ref = scipy.sparse.linalg.lsqr(A, b, atol=1e-14, btol=1e-14, iter_lim=10000)[0]
    assert res.rank == 60
    np.testing.assert_allclose(res.x, ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(
        res.x, np.linalg.lstsq(A.toarray(), b, rcond=None)[0], rtol=1e-9, atol=1e-11
    )


@pytest.mark.parametrize("rank", [3, 6])
def test_lstsq_rank_deficient_reports_rank_and_optimal_residual(rng, rank):
    m, n = 50, 9
    A = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))
    b = rng.standard_normal(m)
    res = sl.lstsq(A, b)
    assert res.rank == np.linalg.matrix_rank(A) == rank
    x_np = np.linalg.lstsq(A, b, rcond=None)[0]
    # Basic (not minimum-norm) solution, but the same optimal residual.
    np.testing.assert_allclose(
        np.linalg.norm(A @ res.x - b), np.linalg.norm(A @ x_np - b), rtol=1e-9
    )
    # Normal equations hold.
    np.testing.assert_allclose(A.T @ (A @ res.x - b), 0.0, atol=1e-9)


def test_lstsq_zero_column_is_rank_deficient(rng):
    A = rng.standard_normal((20, 4))
    A[:, 2] = 0.0
    res = sl.lstsq(A, rng.standard_normal(20))
    assert res.rank == 3


def spd(rng, n):
    M = rng.standard_normal((n, n))
    return M @ M.T + n * np.eye(n)


@pytest.mark.parametrize("sparse_input", [False, True])
def test_cholesky_solve_matches_scipy(rng, sparse_input):
    A = spd(rng, 25)
    b = rng.standard_normal((25, 2))
    f = sl.CholeskyFactor(sp.csc_matrix(A) if sparse_input else A)
    np.testing.assert_allclose(
        f.solve(b), scipy.linalg.cho_solve(scipy.linalg.cho_factor(A), b), rtol=1e-10
    )
    np.testing.assert_allclose(f.logdet(), np.linalg.slogdet(A)[1], rtol=1e-12)


def test_cholesky_sparse_laplacian_and_refactorize(rng):
    n = 400
    L = sp.diags(
        [-np.ones(n - 1), 2.0 * np.ones(n) + 0.01, -np.ones(n - 1)], [-1, 0, 1], format="csc"
    )
    b = rng.standard_normal(n)
    f = sl.CholeskyFactor(L)
    np.testing.assert_allclose(L @ f.solve(b), b, rtol=1e-9, atol=1e-9)
    L2 = (L * 3.0).tocsc()
    f.refactorize(L2)
    np.testing.assert_allclose(L2 @ f.solve(b), b, rtol=1e-9, atol=1e-9)


def test_ldlt_factors_quasidefinite_kkt(rng):
    H = spd(rng, 8)
    E = rng.standard_normal((3, 8))
    K = np.block([[H, E.T], [E, -1e-8 * np.eye(3)]])
    rhs = rng.standard_normal(11)
    x = sl.CholeskyFactor(K, kind="ldlt").solve(rhs)
    np.testing.assert_allclose(x, np.linalg.solve(K, rhs), rtol=1e-7, atol=1e-9)


# ---- bad input: ValueError naming the argument, never a crash ----


def test_not_positive_definite_raises_value_error(rng):
    A = -spd(rng, 5)
    with pytest.raises(ValueError, match="not positive definite"):
        sl.CholeskyFactor(A)
    with pytest.raises(softkoop.NotPositiveDefiniteError):
        sl.CholeskyFactor(A)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: sl.lstsq(np.ones((4, 3)), np.ones(5)), "b: expected 4 rows"),
        (lambda: sl.lstsq(np.ones(4), np.ones(4)), "A: expected a 2-D"),
        (lambda: sl.lstsq(np.array([[1.0, np.nan], [0, 1]]), np.ones(2)), "A: contains NaN"),
        (lambda: sl.lstsq(np.eye(2), np.array([1.0, np.inf])), "b: contains NaN or inf"),
        (lambda: sl.lstsq(np.zeros((0, 3)), np.zeros(0)), "A: must have at least one row"),
        (lambda: sl.lstsq(np.eye(3), np.ones(3), tol=-1.0), "tol"),
        (lambda: sl.CholeskyFactor(np.ones((3, 4))), "A: expected a non-empty square"),
        (
            lambda: sl.CholeskyFactor(np.array([[2.0, 1.0], [0.0, 2.0]])),
            "A: matrix is not symmetric",
        ),
        (lambda: sl.CholeskyFactor(np.eye(3), kind="lu"), "kind"),
        (lambda: sl.CholeskyFactor(np.eye(3)).solve(np.ones(4)), "b: expected 3 rows"),
        (
            lambda: sl.CholeskyFactor(sp.csc_matrix(np.eye(3))).refactorize(np.eye(4)),
            "A: expected shape",
        ),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_object_and_complex_arrays_raise_type_error():
    with pytest.raises(TypeError):
        sl.lstsq(np.array([[1 + 1j, 0], [0, 1]]), np.ones(2))
    with pytest.raises((TypeError, ValueError)):
        sl.lstsq([[1.0, 2.0], [3.0]], [1.0, 2.0])


def test_bindings_reject_wrong_dtype_and_malformed_csc():
    core = softkoop._core.linalg
    with pytest.raises(ValueError, match="float64"):
        core.sparse_qr_lstsq_dense(np.ones((3, 2), dtype=np.float32), np.ones((3, 1)))
    with pytest.raises(ValueError, match="row index out of range"):
        core.sparse_qr_lstsq_csc(
            2, 2, np.array([0, 1, 2]), np.array([0, 5]), np.ones(2), np.ones((2, 1))
        )
    with pytest.raises(ValueError, match="indptr"):
        core.CholeskyFactor(2, np.array([0, 1]), np.array([0]), np.ones(1))


def test_long_calls_release_the_gil(rng):
    """A worker thread keeps running Python while SPQR works on a large problem."""
    import threading

    A = rng.standard_normal((3000, 300))
    b = rng.standard_normal(3000)
    ticks = []
    done = threading.Event()

    def spin():
        while not done.is_set():
            ticks.append(1)

    t = threading.Thread(target=spin)
    t.start()
    try:
        before = len(ticks)
        sl.lstsq(A, b)
        during = len(ticks) - before
    finally:
        done.set()
        t.join()
    assert during > 0


# ---- no silent inf/NaN ----


@pytest.mark.parametrize("sparse_input", [False, True])
def test_lstsq_of_a_zero_matrix_matches_numpy(sparse_input):
    A, b = np.zeros((5, 3)), np.arange(5.0)
    res = sl.lstsq(sp.csc_matrix(A) if sparse_input else A, b)
    x_ref, _, rank_ref, _ = np.linalg.lstsq(A, b, rcond=None)
    np.testing.assert_array_equal(res.x, x_ref)
    assert res.rank == rank_ref == 0


def test_failed_refactorize_leaves_no_broken_factor(rng):
    A = spd(rng, 6)
    b = rng.standard_normal(6)
    f = sl.CholeskyFactor(A)
    with pytest.raises(softkoop.NotPositiveDefiniteError):
        f.refactorize(-A)
    with pytest.raises(
        ValueError, match="last refactorize failed .*call refactorize with a matrix that factors"
    ):
        f.solve(b)
    with pytest.raises(ValueError, match="last refactorize failed"):
        f.logdet()
    f.refactorize(2.0 * A)  # a good matrix makes it usable again
    np.testing.assert_allclose(f.solve(b), np.linalg.solve(2.0 * A, b), rtol=1e-9)
    np.testing.assert_allclose(f.logdet(), np.linalg.slogdet(2.0 * A)[1], rtol=1e-12)


def test_ldlt_logdet_of_indefinite_matrices(rng):
    H = spd(rng, 6)
    E = rng.standard_normal((1, 6))
    K = np.block([[H, E.T], [E, -np.eye(1)]])  # one negative eigenvalue: det < 0
    sign, logabs = np.linalg.slogdet(K)
    assert sign < 0
    f = sl.CholeskyFactor(K, kind="ldlt")
    with pytest.raises(
        ValueError,
        match=r"log det is undefined, the matrix is indefinite with det < 0 \(1 negative",
    ):
        f.logdet()
    E2 = rng.standard_normal((2, 6))
    K2 = np.block([[H, E2.T], [E2, -np.eye(2)]])  # two negative eigenvalues: det > 0
    sign2, logabs2 = np.linalg.slogdet(K2)
    assert sign2 > 0
    np.testing.assert_allclose(sl.CholeskyFactor(K2, kind="ldlt").logdet(), logabs2, rtol=1e-10)
