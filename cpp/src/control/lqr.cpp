// DARE by structure-preserving doubling (see lqr.hpp).
#include "softkoop/control/lqr.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <complex>
#include <vector>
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

namespace {

// Distinct eigenvalues of A with |λ| ≥ 1 − margin (those a PBH test must examine).
std::vector<std::complex<double>> eigenvalues_outside(CRef<MatX> A, double margin) {
  Eigen::EigenSolver<MatX> es(A, false);
  if (es.info() != Eigen::Success) throw SolverError("eigen-decomposition of A failed");
  std::vector<std::complex<double>> out;
  for (Index i = 0; i < A.rows(); ++i) {
    const std::complex<double> lam = es.eigenvalues()[i];
    if (std::abs(lam) < 1.0 - margin) continue;
    bool seen = false;
    for (const auto& t : out) seen |= std::abs(t - lam) <= 1e-8 * std::max(1.0, std::abs(lam));
    if (!seen) out.push_back(lam);
  }
  return out;
}

// Smallest singular value of the PBH pencil [(A − λI)/‖A‖, C/‖C‖] (stacked side by side for
// controllability, on top of each other for observability). Each block is scaled by its own
// norm, so the test is invariant to scaling A, B or C: A = 1e10·I, B = I is as stabilisable as
// A = 2·I, B = I (eigenvalues carry rounding errors ≈ eps ‖A‖, hence the relative threshold).
double pbh_margin(CRef<MatX> A, CRef<MatX> C, std::complex<double> lam, bool columns) {
  const Index N = A.rows();
  const double sa = std::max(A.norm(), std::abs(lam)), sc = C.norm();
  if (sc == 0.0) return 0.0;
  Eigen::MatrixXcd M =
      columns ? Eigen::MatrixXcd(N, N + C.cols()) : Eigen::MatrixXcd(N + C.rows(), N);
  Eigen::MatrixXcd Al = A.cast<std::complex<double>>();
  Al.diagonal().array() -= lam;
  Al /= (sa > 0 ? sa : 1.0);
  const Eigen::MatrixXcd Cs = C.cast<std::complex<double>>() / sc;
  M << Al, Cs;  // the comma initialiser places Cs right of Al, or below it when Al spans M's width
  Eigen::BDCSVD<Eigen::MatrixXcd> svd(M);
  return svd.singularValues()[N - 1];
}

}  // namespace

bool is_stabilizable(CRef<MatX> A, CRef<MatX> B, double tol, double margin) {
  require_square(A, "A");
  require(B.rows() == A.rows(), "B: row count must match A");
  // PBH rank test: rank [A − λI, B] = N for every |λ| ≥ 1. The smallest singular value is
  // robust to repeated eigenvalues (an eigenvector test is not).
  for (const auto& lam : eigenvalues_outside(A, margin))
    if (pbh_margin(A, B, lam, true) <= tol) return false;
  return true;
}

namespace {

// Q^{1/2} of a symmetric PSD Q (negative rounding-level eigenvalues clipped to 0).
MatX sqrt_psd(CRef<MatX> Q) {
  Eigen::SelfAdjointEigenSolver<MatX> es(Q);
  return es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() *
         es.eigenvectors().transpose();
}

double spectral_radius(CRef<MatX> M) {
  Eigen::EigenSolver<MatX> es(M, false);
  if (es.info() != Eigen::Success) throw SolverError("eigen-decomposition of A - B K failed");
  return es.eigenvalues().cwiseAbs().maxCoeff();
}

// X = Σ_k (Acᵀ)^k W Ac^k, the solution of the Stein equation X = Acᵀ X Ac + W for a stable Ac,
// by Smith's doubling (X += Mᵀ X M, M ← M², each step doubles the number of terms).
MatX stein(const MatX& Ac, const MatX& W) {
  MatX X = W, M = Ac;
  for (int k = 0; k < 80; ++k) {
    MatX dX = M.transpose() * X * M;
    X += dX;
    X = 0.5 * (X + X.transpose()).eval();
    if (dX.lpNorm<Eigen::Infinity>() <= 1e-16 * std::max(1.0, X.lpNorm<Eigen::Infinity>()))
      return X;
    M = (M * M).eval();
  }
  throw SolverError("DARE: the Stein iteration of the Newton refinement did not converge");
}

// Hewer's Newton iteration from a stabilising gain K: P ← Stein(A − BK, Q + KᵀRK),
// K ← (R + BᵀPB)⁻¹BᵀPA. Every iterate stays stabilising and P converges (quadratically) to the
// stabilising DARE solution, which detectability of (A, Q^{1/2}) is not needed for.
void newton_refine(CRef<MatX> A, CRef<MatX> B, CRef<MatX> Q, CRef<MatX> R, MatX& K, MatX& P,
                   int& iters) {
  for (int k = 0; k < 60; ++k) {
    const MatX Ac = A - B * K;
    MatX Pn = stein(Ac, Q + K.transpose() * R * K);
    const MatX BtP = B.transpose() * Pn;
    K = (R + BtP * B).llt().solve(BtP * A);
    const double change = (Pn - P).lpNorm<Eigen::Infinity>();
    P.swap(Pn);
    ++iters;
    if (change <= 1e-13 * std::max(1.0, P.lpNorm<Eigen::Infinity>())) return;
  }
}

// The doubling iteration of the header; returns false if it did not converge.
bool doubling(CRef<MatX> A, CRef<MatX> B, CRef<MatX> Q, CRef<MatX> R, const DARESettings& settings,
              MatX& P, int& iters) {
  const Index N = A.rows();
  Eigen::LLT<MatX> rllt(R);
  MatX Ak = A;
  MatX Gk = B * rllt.solve(B.transpose());
  MatX Hk = Q;
  const MatX I = MatX::Identity(N, N);
  bool converged = false;
  iters = 0;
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
    iters = k + 1;
    // Updates scale with ‖A_k‖², and A_k → 0 quadratically: once it is negligible the
    // remaining corrections are below rounding even if `change` sits on a rounding floor.
    if (change <= settings.tol * std::max(1.0, Hk.lpNorm<Eigen::Infinity>()) ||
        Ak.lpNorm<Eigen::Infinity>() < 1e-13) {
      converged = true;
      break;
    }
  }
  P = std::move(Hk);
  return converged;
}

}  // namespace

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

  DAREResult out;
  MatX P, K;
  double radius = -1;
  // K, the relative DARE residual and the closed-loop radius of a candidate P.
  auto assess = [&](const MatX& Pc) {
    const MatX BtP = B.transpose() * Pc;
    K = (R + BtP * B).llt().solve(BtP * A);
    const MatX res = A.transpose() * Pc * A - Pc - (BtP * A).transpose() * K + Q;
    out.residual = res.norm() / std::max(1.0, Pc.norm());
    radius = std::isfinite(out.residual) ? spectral_radius(A - B * K) : -1.0;
  };
  const bool converged = doubling(A, B, Q, R, settings, P, out.iterations);
  if (converged) assess(P);
  if (!converged || !(out.residual <= 1e-6) || !(radius < 1.0)) {
    // The doubling converges to the stabilising solution when (A, Q^{1/2}) is detectable. If an
    // eigenvalue of A with |λ| ≥ 1 is unobservable through Q, it may instead settle on a
    // non-stabilising solution (e.g. Q = 0 on an unstable mode: P = 0 there, the mode kept) or
    // stall. The stabilising solution still exists unless such an eigenvalue is on the unit circle.
    const MatX Qh = sqrt_psd(Q);
    for (const auto& lam : eigenvalues_outside(A, 1e-8)) {
      if (std::abs(std::abs(lam) - 1.0) > 1e-8) continue;
      if (pbh_margin(A, Qh, lam, false) <= 1e-9) {
        std::ostringstream os;
        os << "Q: the eigenvalue " << lam.real() << (lam.imag() < 0 ? " - " : " + ")
           << std::abs(lam.imag())
           << "i of A lies on the unit circle and has no weight in Q ((A, Q^{1/2}) is not "
              "detectable "
              "there), so no stabilising LQR gain exists; give that mode weight in Q";
        throw InvalidArgument(os.str());
      }
    }
    // Any stabilising gain starts Hewer's Newton iteration: the doubling with a positive
    // definite Q + δI (then (A, (Q + δI)^{1/2}) is observable) provides one.
    const double delta = 1e-6 * std::max(1.0, Q.lpNorm<Eigen::Infinity>());
    int it0 = 0;
    if (!doubling(A, B, Q + delta * MatX::Identity(N, N), R, settings, P, it0)) {
      std::ostringstream os;
      os << "DARE: doubling did not converge in " << out.iterations + it0
         << " steps; (A, B) may be nearly unstabilisable or (Q, A) undetectable";
      throw SolverError(os.str());
    }
    out.iterations += it0;
    const MatX BtP0 = B.transpose() * P;
    K = (R + BtP0 * B).llt().solve(BtP0 * A);
    if (!(spectral_radius(A - B * K) < 1.0))
      throw SolverError(
          "DARE: found no stabilising gain to start the Newton refinement; (A, B) may be nearly "
          "unstabilisable");
    newton_refine(A, B, Q, R, K, P, out.iterations);
    assess(P);
  }
  if (!std::isfinite(out.residual) || out.residual > 1e-6) {
    std::ostringstream os;
    os << "DARE: the solution is inaccurate (relative residual " << out.residual
       << "); (A, B) may not be stabilisable";
    throw SolverError(os.str());
  }
  // Checked always (not only when asked for): a gain that does not stabilise is never returned.
  if (!(radius < 1.0)) {
    std::ostringstream os;
    os << "DARE: the computed gain does not stabilise the closed loop (spectral radius of A - B K "
          "= "
       << radius << "); (A, B) may be nearly unstabilisable";
    throw SolverError(os.str());
  }
  out.P = std::move(P);
  out.K = std::move(K);
  out.closed_loop_radius = compute_radius ? radius : -1.0;
  return out;
}

}  // namespace softkoop::control
