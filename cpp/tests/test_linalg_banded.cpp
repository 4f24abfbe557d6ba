// The band solvers of softkoop/linalg: BandedLU (banded_lu.hpp, LU with threshold pivoting)
// and BandedBlockLU (banded_block_lu.hpp, block-tridiagonal LU) against a dense LU, for sizes
// that fill the last block or not, for the baseline and the AVX2 sweeps, and their error cases.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>

#include "softkoop/common/errors.hpp"
#include "softkoop/common/isa.hpp"
#include "softkoop/linalg/banded_block_lu.hpp"
#include "softkoop/linalg/banded_lu.hpp"

using namespace softkoop;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

/// A random n x n band matrix (entries spread·N(0, 1), plus `diag` on the diagonal) in band
/// storage and as a dense copy, and a random right-hand side.
struct BandCase {
  linalg::BandedLU band;
  MatrixXd dense;
  VectorXd b;
  BandCase(int n, int kl, int ku, double spread, double diag, unsigned seed)
      : band(n, kl, ku), dense(MatrixXd::Zero(n, n)) {
    std::mt19937 gen(seed);
    std::normal_distribution<double> nd;
    for (int i = 0; i < n; ++i)
      for (int j = std::max(0, i - kl); j <= std::min(n - 1, i + ku); ++j) {
        const double v = spread * nd(gen) + (i == j ? diag : 0.0);
        dense(i, j) = band.at(i, j) = v;
      }
    b = VectorXd::NullaryExpr(n, [&](Eigen::Index) { return nd(gen); });
  }
  /// |x − x_dense| / |x_dense| of the banded LU's solve (band.factor() must have succeeded).
  double solve_error() const {
    VectorXd x = b;
    band.solve(x.data());
    const VectorXd ref = dense.partialPivLu().solve(b);
    return (x - ref).norm() / ref.norm();
  }
};

double relative_error(const VectorXd& x, const VectorXd& ref) {
  return (x - ref).norm() / ref.norm();
}

}  // namespace

TEST(BandedLU, SolvesLikeADenseLU) {
  BandCase c(40, 5, 7, 1.0, 0.1, 3);  // weak diagonal: pivoting is needed
  ASSERT_TRUE(c.band.factor());
  EXPECT_TRUE(c.band.pivoted());
  EXPECT_LT(c.solve_error(), 1e-10);
  VectorXd x = c.b;
  c.band.solve(x.data());
  EXPECT_LT((c.dense * x - c.b).norm(), 1e-10 * c.b.norm());
}

TEST(BandedLU, SolvesADiagonallyDominantMatrixWithoutInterchanges) {
  // The stepper's equilibrated Jacobians need no row interchange: the solve then takes the
  // row-by-row path of width ku, which must agree with a dense LU as well.
  BandCase c(57, 11, 11, 0.02, 1.0, 4);
  ASSERT_TRUE(c.band.factor(0.1));
  EXPECT_FALSE(c.band.pivoted());
  EXPECT_LT(c.solve_error(), 1e-12);
}

TEST(BandedLU, ThresholdPivotingKeepsAnAcceptableDiagonal) {
  // A diagonal of 1 against off-diagonal entries of spread 0.3: classic partial pivoting
  // interchanges rows; a threshold of 0.1 keeps every diagonal and still solves to round-off.
  BandCase classic(30, 2, 2, 0.3, 1.0, 6), threshold(30, 2, 2, 0.3, 1.0, 6);
  ASSERT_TRUE(classic.band.factor(1.0));
  EXPECT_TRUE(classic.band.pivoted());
  EXPECT_LT(classic.solve_error(), 1e-12);
  ASSERT_TRUE(threshold.band.factor(0.1));
  EXPECT_FALSE(threshold.band.pivoted());
  EXPECT_LT(threshold.solve_error(), 1e-12);
  EXPECT_THROW(threshold.band.factor(0.0), InvalidArgument);
}

TEST(BandedLU, ReportsASingularMatrix) {
  linalg::BandedLU band(4, 1, 1);
  for (int i = 0; i < 4; ++i) band.at(i, i) = 1.0;
  band.at(2, 2) = 0.0;
  EXPECT_FALSE(band.factor());
  EXPECT_FALSE(band.factored());
}

TEST(BandedBlockLU, SolvesLikeADenseLU) {
  // The stepper's sizes (6 n_e + 3: 123, 483) leave a partial last block; 48 fills it; 7 is
  // a single padded block; a half bandwidth of exactly kBlock still couples neighbours only.
  struct Size {
    int n, kl, ku;
  };
  for (const Size sz : {Size{123, 11, 11}, Size{483, 11, 11}, Size{48, 11, 11}, Size{7, 3, 3},
                        Size{61, 2, 5}, Size{50, 12, 12}}) {
    BandCase c(sz.n, sz.kl, sz.ku, 0.3, 2.0, 11 + sz.n);
    linalg::BandedBlockLU lu;
    ASSERT_TRUE(lu.factor(c.band)) << "n = " << sz.n;
    EXPECT_EQ(lu.size(), sz.n);
    const VectorXd ref = c.dense.partialPivLu().solve(c.b);
    for (const common::Isa isa : {common::Isa::Baseline, common::Isa::Avx2}) {
      if (!common::cpu_runs(isa)) continue;
      VectorXd x = c.b;
      lu.solve_with(isa, x.data());
      EXPECT_LT(relative_error(x, ref), 1e-12) << "n = " << sz.n << ", " << common::isa_name(isa);
      EXPECT_LT((c.dense * x - c.b).norm(), 1e-12 * c.b.norm());
    }
    VectorXd x = c.b;
    lu.solve(x.data());  // the build the process selects
    EXPECT_LT(relative_error(x, ref), 1e-12);
  }
}

TEST(BandedBlockLU, PivotsInsideADiagonalBlock) {
  // A zero diagonal entry inside each block: elimination without interchanges would divide by
  // zero, the block inverse with partial pivoting does not.
  BandCase c(36, 11, 11, 1.0, 0.0, 5);
  for (int m = 0; m < 3; ++m) c.dense(12 * m, 12 * m) = c.band.at(12 * m, 12 * m) = 0.0;
  linalg::BandedBlockLU lu;
  ASSERT_TRUE(lu.factor(c.band));
  VectorXd x = c.b;
  lu.solve(x.data());
  EXPECT_LT(relative_error(x, c.dense.partialPivLu().solve(c.b)), 1e-10);
}

TEST(BandedBlockLU, AgreesWithTheBandedLU) {
  BandCase c(123, 11, 11, 0.05, 1.0, 8);
  linalg::BandedLU banded = c.band;
  linalg::BandedBlockLU block;
  ASSERT_TRUE(block.factor(c.band));
  ASSERT_TRUE(banded.factor(0.1));
  VectorXd x = c.b, y = c.b;
  block.solve(x.data());
  banded.solve(y.data());
  EXPECT_LT(relative_error(x, y), 1e-13);
}

TEST(BandedBlockLU, ReportsASingularOrNonFiniteMatrix) {
  linalg::BandedLU band(20, 1, 1);
  for (int i = 0; i < 20; ++i) band.at(i, i) = 1.0;
  band.at(14, 14) = 0.0;  // a zero row and column: singular
  linalg::BandedBlockLU lu;
  EXPECT_FALSE(lu.factor(band));
  EXPECT_FALSE(lu.factored());
  VectorXd x = VectorXd::Ones(20);
  EXPECT_THROW(lu.solve(x.data()), InvalidArgument);
  band.at(14, 14) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(lu.factor(band));
  band.at(14, 14) = 1.0;
  EXPECT_TRUE(lu.factor(band));
}

TEST(BandedBlockLU, RefusesABandWiderThanABlock) {
  linalg::BandedLU band(40, 13, 2);
  linalg::BandedBlockLU lu;
  EXPECT_THROW(lu.factor(band), InvalidArgument);
}
