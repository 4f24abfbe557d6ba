// BilinearRollout (koopman/bilinear_model.hpp) against the naive recursion
// z+ = A z + B u + sum_j u_j H_j z, with sparse and dense bilinear rows, and its checks.

#include <gtest/gtest.h>

#include <random>

#include "softkoop/common/errors.hpp"
#include "softkoop/koopman/bilinear_model.hpp"

using namespace softkoop;
using namespace softkoop::koopman;

namespace {

MatX random_matrix(Index r, Index c, std::mt19937& g, double scale) {
  std::normal_distribution<double> n(0.0, scale);
  MatX a(r, c);
  for (Index i = 0; i < r; ++i)
    for (Index j = 0; j < c; ++j) a(i, j) = n(g);
  return a;
}

// The reference: z+ = A z + B u + sum_j u_j H_j z with H_j the j-th (N, N) block of H.
VecX naive_step(const MatX& A, const MatX& B, const MatX& H, const VecX& z, const VecX& u) {
  const Index N = A.rows();
  VecX out = A * z + B * u;
  for (Index j = 0; j < u.size(); ++j) out += u[j] * (H.middleRows(j * N, N) * z);
  return out;
}

void check_against_naive(bool sparse_rows) {
  std::mt19937 g(sparse_rows ? 3 : 4);
  const Index N = 11, m = 3, p = 4, T = 40;
  MatX A = random_matrix(N, N, g, 0.3 / std::sqrt(double(N)));
  MatX B = random_matrix(N, m, g, 1.0), C = random_matrix(p, N, g, 1.0);
  MatX H = random_matrix(m * N, N, g, 0.05);
  if (sparse_rows)  // a structured fit: only rows 0, 1, 7 carry bilinear terms
    for (Index j = 0; j < m; ++j)
      for (Index r = 0; r < N; ++r)
        if (r != 0 && r != 1 && r != 7) H.row(j * N + r).setZero();
  BilinearRollout roll(A, B, H, C);
  VecX z = random_matrix(N, 1, g, 1.0);
  MatX U = random_matrix(T, m, g, 1.0);  // row-major copy below
  std::vector<double> u(T * m), Y((T + 1) * p);
  for (Index k = 0; k < T; ++k)
    for (Index j = 0; j < m; ++j) u[k * m + j] = U(k, j);
  roll.simulate(z.data(), u.data(), T, Y.data());
  VecX zr = z;
  for (Index k = 0; k <= T; ++k) {
    VecX y = C * zr;
    for (Index i = 0; i < p; ++i) EXPECT_NEAR(Y[k * p + i], y[i], 1e-12 * (1 + std::abs(y[i])));
    if (k < T) zr = naive_step(A, B, H, zr, U.row(k).transpose());
  }
  VecX one(N);
  roll.step(z.data(), u.data(), one.data());
  EXPECT_LT((one - naive_step(A, B, H, z, U.row(0).transpose())).norm(), 1e-13);
}

}  // namespace

TEST(KoopmanBilinear, MatchesNaiveRecursionDenseRows) { check_against_naive(false); }

TEST(KoopmanBilinear, MatchesNaiveRecursionSparseRows) { check_against_naive(true); }

TEST(KoopmanBilinear, BadInputAndDivergence) {
  const Index N = 3, m = 2;
  EXPECT_THROW(BilinearRollout(MatX::Identity(N, N), MatX::Zero(N, m), MatX::Zero(N, N),
                               MatX::Identity(1, N)),
               InvalidArgument);  // H needs m N rows
  MatX A = 3.0 * MatX::Identity(N, N);
  BilinearRollout big(A, MatX::Zero(N, m), MatX::Zero(m * N, N), MatX::Identity(1, N));
  std::vector<double> z{1.0, 1.0, 1.0}, u(2 * 1000, 0.0), Y(1001);
  EXPECT_THROW(big.simulate(z.data(), u.data(), 1000, Y.data()), SimulationDiverged);
}
