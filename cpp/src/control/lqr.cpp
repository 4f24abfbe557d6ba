// DARE by structure-preserving doubling (see lqr.hpp).
#include "softkoop/control/lqr.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <vector>
#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::control {

namespace {

void check_sym(CRef<MatX> a, const char* name, bool definite) {
  require_finite(a, name);
  require_symmetric(a, name);
  const double scale = std::max(1.0, a.cwiseAbs().maxCoeff());
  if (definite) {
    Eigen::LLT<MatX> llt(a);
    if (llt.info() != Eigen::Success)
      throw InvalidArgument(std::string(name) + ": matrix must be positive definite");
  } else {
    // LDLᵀ with pivoting detects negative pivots of an indefinite matrix cheaply.
    Eigen::LDLT<MatX> ldlt(a);
    const double dmin = ldlt.vectorD().minCoeff();
    if (dmin < -1e-8 * scale) {  // info() also flags harmless -eps pivots of a singular PSD matrix
      std::ostringstream os;
      os << name << ": matrix must be positive semidefinite (negative pivot " << dmin << ")";
      throw InvalidArgument(os.str());
    }
  }
}

}  // namespace

bool is_stabilizable(CRef<MatX> A, CRef<MatX> B, double tol, double margin) {
  require_square(A, "A");
  require(B.rows() == A.rows(), "B: row count must match A");
  const Index N = A.rows(), m = B.cols();
  Eigen::EigenSolver<MatX> es(A, false);
  if (es.info() != Eigen::Success) throw SolverError("eigen-decomposition of A failed");
  const double scale = std::max({1.0, A.norm(), B.norm()});
  std::vector<std::complex<double>> tested;
  for (Index i = 0; i < N; ++i) {
    const std::complex<double> lam = es.eigenvalues()[i];
    if (std::abs(lam) < 1.0 - margin) continue;
    bool seen = false;
    for (const auto& t : tested) seen |= std::abs(t - lam) <= 1e-8 * std::max(1.0, std::abs(lam));
    if (seen) continue;
    tested.push_back(lam);
    // PBH rank test: rank [A − λI, B] = N for every |λ| ≥ 1. The smallest singular value is
    // robust to repeated eigenvalues (an eigenvector test is not).
    Eigen::MatrixXcd M(N, N + m);
    M.leftCols(N) = A.cast<std::complex<double>>();
    M.leftCols(N).diagonal().array() -= lam;
    M.rightCols(m) = B.cast<std::complex<double>>();
    Eigen::BDCSVD<Eigen::MatrixXcd> svd(M);
    if (svd.singularValues()[N - 1] <= tol * scale) return false;
  }
  return true;
}

DAREResult solve_dare(CRef<MatX> A, CRef<MatX> B, CRef<MatX> Q, CRef<MatX> R,
                      bool check_stabilizable, bool compute_radius, DARESettings settings) {
  require_square(A, "A");
  const Index N = A.rows(), m = B.cols();
  require(N > 0 && m > 0, "A, B: empty system");
  require_finite(A, "A");
  require_shape(B, N, m, "B");
  require_finite(B, "B");
  require_shape(Q, N, N, "Q");
  require_shape(R, m, m, "R");
  check_sym(Q, "Q", false);
  check_sym(R, "R", true);
  if (check_stabilizable && !is_stabilizable(A, B))
    throw InvalidArgument(
        "(A, B) is not stabilisable: an eigenvalue of A with |lambda| >= 1 is uncontrollable "
        "(PBH test); no stabilising LQR gain exists");

  Eigen::LLT<MatX> rllt(R);
  MatX Ak = A;
  MatX Gk = B * rllt.solve(B.transpose());
  MatX Hk = Q;
  const MatX I = MatX::Identity(N, N);
  DAREResult out;
  bool converged = false;
  MatX W(N, N), X1(N, N), X2(N, N), Anew(N, N), Gnew(N, N), Hnew(N, N);
  for (int k = 0; k < settings.max_iter; ++k) {
    W = I;
    W.noalias() += Gk * Hk;
    Eigen::PartialPivLU<MatX> lu(W);
    X1 = lu.solve(Ak);
    X2 = lu.solve(Gk);
    Anew.noalias() = Ak * X1;
    Gnew = Gk;
    Gnew.noalias() += Ak * (X2 * Ak.transpose());
    Hnew = Hk;
    Hnew.noalias() += Ak.transpose() * (Hk * X1);
    Gnew = 0.5 * (Gnew + Gnew.transpose()).eval();
    Hnew = 0.5 * (Hnew + Hnew.transpose()).eval();
    if (!Hnew.allFinite()) break;
    const double change = (Hnew - Hk).lpNorm<Eigen::Infinity>();  // max-abs: no overflow
    Ak.swap(Anew);
    Gk.swap(Gnew);
    Hk.swap(Hnew);
    out.iterations = k + 1;
    // Updates scale with ‖A_k‖², and A_k → 0 quadratically: once it is negligible the
    // remaining corrections are below rounding even if `change` sits on a rounding floor.
    if (change <= settings.tol * std::max(1.0, Hk.lpNorm<Eigen::Infinity>()) ||
        Ak.lpNorm<Eigen::Infinity>() < 1e-13) {
      converged = true;
      break;
    }
  }
  if (!converged) {
    std::ostringstream os;
    os << "DARE: doubling did not converge in " << out.iterations
       << " steps; (A, B) may be nearly unstabilisable or (Q, A) undetectable";
    throw SolverError(os.str());
  }
  out.P = std::move(Hk);
  const MatX BtP = B.transpose() * out.P;
  const MatX S = R + BtP * B;
  out.K = S.llt().solve(BtP * A);
  const MatX res = A.transpose() * out.P * A - out.P - (BtP * A).transpose() * out.K + Q;
  out.residual = res.norm() / std::max(1.0, out.P.norm());
  if (!std::isfinite(out.residual) || out.residual > 1e-6) {
    std::ostringstream os;
    os << "DARE: doubling produced an inaccurate solution (relative residual " << out.residual
       << "); (A, B) may not be stabilisable";
    throw SolverError(os.str());
  }
  if (compute_radius) {
    Eigen::EigenSolver<MatX> es(A - B * out.K, false);
    out.closed_loop_radius = es.eigenvalues().cwiseAbs().maxCoeff();
  }
  return out;
}

}  // namespace softkoop::control
