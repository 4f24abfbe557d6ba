// softkoop::linalg against dense Eigen references.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "softkoop/common/errors.hpp"
#include "softkoop/linalg/sparse.hpp"

using namespace softkoop;
using linalg::CholeskyFactor;
using linalg::SparseMatrix;

TEST(SparseQR, FullRankMatchesDenseQR) {
  MatX A = MatX::Random(60, 8);
  MatX B = MatX::Random(60, 2);
  auto r = linalg::sparse_qr_lstsq(A, B);
  EXPECT_EQ(r.rank, 8);
  MatX ref = A.colPivHouseholderQr().solve(B);
  EXPECT_LT((r.x - ref).norm(), 1e-10 * ref.norm());
}

TEST(SparseQR, RankDeficientIsDetected) {
  MatX A = MatX::Random(40, 3) * MatX::Random(3, 6);
  auto r = linalg::sparse_qr_lstsq(A, MatX::Random(40, 1));
  EXPECT_EQ(r.rank, 3);
}

TEST(SparseQR, RejectsMismatchAndNaN) {
  MatX A = MatX::Random(5, 2);
  EXPECT_THROW(linalg::sparse_qr_lstsq(A, MatX::Random(4, 1)), InvalidArgument);
  A(1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(linalg::sparse_qr_lstsq(A, MatX::Random(5, 1)), InvalidArgument);
}

TEST(Cholesky, SolvesSpdAndRefactorizes) {
  MatX M = MatX::Random(12, 12);
  MatX A = M * M.transpose() + 12.0 * MatX::Identity(12, 12);
  SparseMatrix S = A.sparseView();
  CholeskyFactor f(S);
  MatX b = MatX::Random(12, 3);
  EXPECT_LT((A * f.solve(b) - b).norm(), 1e-10);
  EXPECT_NEAR(f.log_determinant(), std::log(A.determinant()), 1e-9);
  SparseMatrix S2 = (2.0 * A).sparseView();
  f.refactorize(S2);
  EXPECT_LT((2.0 * A * f.solve(b) - b).norm(), 1e-10);
}

TEST(Cholesky, IndefiniteThrowsNotPositiveDefinite) {
  MatX A = -MatX::Identity(4, 4);
  SparseMatrix S = A.sparseView();
  EXPECT_THROW(CholeskyFactor f(S), NotPositiveDefinite);
}

TEST(Cholesky, LdltHandlesQuasiDefinite) {
  MatX K(3, 3);
  K << 4, 1, 1, 1, 3, 0, 1, 0, -2;
  SparseMatrix S = K.sparseView();
  CholeskyFactor f(S, CholeskyFactor::Kind::LDLT);
  Eigen::Vector3d b(1, 2, 3);
  EXPECT_LT((K * f.solve(b) - b).norm(), 1e-12);
}
