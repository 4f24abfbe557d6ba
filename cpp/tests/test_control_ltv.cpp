// LTV condensing against an explicit rollout, causality, and argument checks.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "softkoop/common/errors.hpp"
#include "softkoop/control/condensed_ltv.hpp"

using namespace softkoop;
using namespace softkoop::control;

namespace {

MatX randn(Index r, Index c, std::mt19937& g, double scale = 1.0) {
  std::normal_distribution<double> n(0.0, scale);
  MatX a(r, c);
  for (Index j = 0; j < c; ++j)
    for (Index i = 0; i < r; ++i) a(i, j) = n(g);
  return a;
}

}  // namespace

TEST(CondenseLTV, MatchesRollout) {
  std::mt19937 g(3);
  const Index T = 6, N = 5, m = 2, p = 3;
  MatX A = randn(T * N, N, g, 0.4), B = randn(T * N, m, g), c = randn(N, T, g);
  MatX C = randn((T + 1) * p, N, g), y0 = randn(p, T + 1, g);
  VecX z0 = randn(N, 1, g), U = randn(m * T, 1, g);
  const LTVPrediction pr = condense_ltv(A, B, c, C, y0, z0);
  VecX z = z0, Y(p * T);
  for (Index k = 0; k < T; ++k) {
    z = A.middleRows(k * N, N) * z + B.middleRows(k * N, N) * U.segment(k * m, m) + c.col(k);
    Y.segment(k * p, p) = C.middleRows((k + 1) * p, p) * z + y0.col(k + 1);
  }
  EXPECT_LT((pr.Gamma * U + pr.free - Y).cwiseAbs().maxCoeff(), 1e-12);
  for (Index k = 0; k + 1 < T; ++k)  // y_{k+1} does not depend on u_{k+1}, …
    EXPECT_EQ(pr.Gamma.block(k * p, (k + 1) * m, p, (T - k - 1) * m).cwiseAbs().maxCoeff(), 0.0);
}

TEST(CondenseLTV, LTIMarkovBlocks) {
  std::mt19937 g(5);
  const Index T = 4, N = 3, m = 1, p = 2;
  MatX A1 = randn(N, N, g, 0.5), B1 = randn(N, m, g), C1 = randn(p, N, g);
  MatX A = A1.replicate(T, 1), B = B1.replicate(T, 1), C = C1.replicate(T + 1, 1);
  const LTVPrediction pr =
      condense_ltv(A, B, MatX::Zero(N, T), C, MatX::Zero(p, T + 1), VecX::Zero(N));
  MatX Ak = MatX::Identity(N, N);
  for (Index i = 0; i < T; ++i) {  // block (i, 0) = C A^i B
    EXPECT_LT((pr.Gamma.block(i * p, 0, p, m) - C1 * Ak * B1).cwiseAbs().maxCoeff(), 1e-13);
    Ak = A1 * Ak;
  }
}

TEST(CondenseLTV, RejectsBadShapes) {
  const Index T = 2, N = 2, m = 1, p = 1;
  MatX A = MatX::Zero(T * N, N), B = MatX::Zero(T * N, m), c = MatX::Zero(N, T);
  MatX C = MatX::Zero((T + 1) * p, N), y0 = MatX::Zero(p, T + 1);
  VecX z0 = VecX::Zero(N);
  EXPECT_THROW(condense_ltv(A.topRows(N), B, c, C, y0, z0), InvalidArgument);
  EXPECT_THROW(condense_ltv(A, B, c, C.topRows(T * p), y0, z0), InvalidArgument);
  EXPECT_THROW(condense_ltv(A, B, c, C, y0, VecX::Zero(N + 1)), InvalidArgument);
  A(0, 0) = std::nan("");
  EXPECT_THROW(condense_ltv(A, B, c, C, y0, z0), InvalidArgument);
}
