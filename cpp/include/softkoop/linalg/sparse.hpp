#pragma once
// Sparse factorisation and least-squares primitives on SuiteSparse.
//
//  * sparse_qr_lstsq: SuiteSparseQR (SPQR) rank-revealing least squares, X = argmin ||A X - B||.
//    Used by EDMD for rank-deficient or ill-conditioned regressions.
//  * CholeskyFactor: CHOLMOD sparse Cholesky (LLᵀ) or LDLᵀ factorisation with solves; used by
//    the sparse (non-condensed) MPC formulation and normal-equation solvers.
//
// Matrices are Eigen column-major sparse matrices with 64-bit indices, which is the index type
// CHOLMOD's "long" interface and SPQR expect on both SuiteSparse 5.12 and 7.x; they are passed to
// SuiteSparse as views (no copy of the values).

#include <Eigen/SparseCore>
#include <cstdint>
#include <memory>

#include "softkoop/common/types.hpp"

namespace softkoop::linalg {

using SparseIndex = std::int64_t;
using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, SparseIndex>;

/// Result of a rank-revealing least-squares solve.
struct LstsqResult {
  MatX x;          ///< (n, k) solution; a basic solution when A is rank deficient
  Index rank = 0;  ///< numerical rank estimated by SPQR with tolerance `tol_used`
  double tol_used = 0.0;
};

/// Solve min ||A X - B||_F with SuiteSparseQR. A is (m, n), B is (m, k).
/// tol < 0 selects SPQR's default (20 (m+n) eps max column norm); columns whose norm falls
/// below tol are treated as dependent, which is what makes the rank revealed.
/// Throws InvalidArgument for size mismatch or non-finite entries.
LstsqResult sparse_qr_lstsq(const SparseMatrix& A, CRef<MatX> B, double tol = -2.0);

/// Dense convenience overload (A is converted to sparse, dropping exact zeros).
LstsqResult sparse_qr_lstsq(CRef<MatX> A, CRef<MatX> B, double tol = -2.0);

/// Sparse symmetric factorisation of A (only the lower triangle is read).
/// kind = LLT requires A positive definite (NotPositiveDefinite otherwise).
/// kind = LDLT factors symmetric quasi-definite matrices (e.g. KKT systems) without pivoting.
class CholeskyFactor {
 public:
  enum class Kind { LLT, LDLT };

  /// Analyse the sparsity pattern and factorise A.
  explicit CholeskyFactor(const SparseMatrix& A, Kind kind = Kind::LLT);
  ~CholeskyFactor();
  CholeskyFactor(const CholeskyFactor&) = delete;
  CholeskyFactor& operator=(const CholeskyFactor&) = delete;
  CholeskyFactor(CholeskyFactor&&) noexcept;
  CholeskyFactor& operator=(CholeskyFactor&&) noexcept;

  /// Re-factorise a matrix with the same sparsity pattern (reuses the analysis). If it throws,
  /// the object keeps no usable factor: solve and log_determinant throw InvalidArgument until
  /// a later refactorize succeeds.
  void refactorize(const SparseMatrix& A);
  /// Solve A X = B for X (B is (n, k)).
  MatX solve(CRef<MatX> B) const;
  /// log(det(A)) (LLT, and LDLT with det > 0). Throws InvalidArgument when det(A) < 0 (an odd
  /// number of negative LDLᵀ pivots), naming log|det| in the message.
  double log_determinant() const;
  Index rows() const { return n_; }
  Kind kind() const { return kind_; }

 private:
  void require_valid() const;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  Index n_ = 0;
  Kind kind_ = Kind::LLT;
};

}  // namespace softkoop::linalg
