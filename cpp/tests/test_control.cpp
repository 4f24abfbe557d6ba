// Core tests for softkoop::control: dense QP (against KKT conditions and a brute-force
// active-set enumeration), condensing (against explicit stacked prediction), warm start,
// infeasibility, sparse form vs dense form, DARE residual.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <limits>
#include <random>

#include "softkoop/common/errors.hpp"
#include "softkoop/control/condensed.hpp"
#include "softkoop/control/lqr.hpp"
#include "softkoop/control/mpc.hpp"
#include "softkoop/control/qp.hpp"
#include "softkoop/control/sparse_mpc.hpp"

using namespace softkoop;
using namespace softkoop::control;

namespace {

const double kInf = std::numeric_limits<double>::infinity();

MatX randn(Index r, Index c, std::mt19937& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  MatX a(r, c);
  for (Index j = 0; j < c; ++j)
    for (Index i = 0; i < r; ++i) a(i, j) = n(g);
  return a;
}

// Brute force for tiny QPs: try every subset of rows at either bound as equalities, keep the
// feasible KKT point with non-negative multipliers (unique for strictly convex QPs).
VecX brute_force(const MatX& H, const VecX& f, const MatX& G, const VecX& lo, const VecX& up) {
  const Index n = H.rows(), nc = G.rows();
  double best = kInf;
  VecX xbest;
  long combos = 1;
  for (Index i = 0; i < nc; ++i) combos *= 3;
  for (long c = 0; c < combos; ++c) {
    std::vector<int> rows, sides;
    long t = c;
    for (Index i = 0; i < nc; ++i, t /= 3) {
      const int s = int(t % 3) - 1;  // -1 lower, 0 inactive, +1 upper
      if (s == 0) continue;
      if (!std::isfinite(s > 0 ? up[i] : lo[i])) goto next;
      rows.push_back(int(i));
      sides.push_back(s);
    }
    {
      const Index q = Index(rows.size());
      if (q > n) continue;
      MatX K = MatX::Zero(n + q, n + q);
      VecX rhs(n + q);
      K.topLeftCorner(n, n) = H;
      rhs.head(n) = -f;
      for (Index k = 0; k < q; ++k) {
        K.block(n + k, 0, 1, n) = G.row(rows[k]);
        K.block(0, n + k, n, 1) = G.row(rows[k]).transpose();
        rhs[n + k] = sides[k] > 0 ? up[rows[k]] : lo[rows[k]];
      }
      Eigen::FullPivLU<MatX> lu(K);
      if (lu.rank() < n + q) continue;
      VecX sol = lu.solve(rhs);
      VecX x = sol.head(n);
      bool ok = true;
      for (Index k = 0; k < q; ++k) ok &= sides[k] * sol[n + k] >= -1e-9;
      VecX gx = G * x;
      for (Index i = 0; i < nc; ++i) ok &= gx[i] <= up[i] + 1e-9 && gx[i] >= lo[i] - 1e-9;
      if (!ok) continue;
      const double obj = 0.5 * x.dot(H * x) + f.dot(x);
      if (obj < best) {
        best = obj;
        xbest = x;
      }
    }
  next:;
  }
  return xbest;
}

}  // namespace

TEST(DenseQP, MatchesBruteForceOnTinyProblems) {
  std::mt19937 g(1);
  for (int trial = 0; trial < 30; ++trial) {
    const Index n = 3, nc = 5;
    MatX M = randn(n, n, g);
    MatX H = M * M.transpose() + 0.3 * MatX::Identity(n, n);
    MatX G = randn(nc, n, g);
    VecX f = 4.0 * randn(n, 1, g);
    VecX x0 = randn(n, 1, g);
    VecX lo = G * x0 - VecX::Constant(nc, 0.5), up = G * x0 + VecX::Constant(nc, 0.5);
    if (trial % 2) lo[0] = -kInf;
    DenseQP qp(H, G);
    QPResult r = qp.solve(f, lo, up);
    ASSERT_EQ(r.status, QPStatus::Solved);
    VecX xb = brute_force(H, f, G, lo, up);
    ASSERT_EQ(xb.size(), n);
    EXPECT_LT((r.x - xb).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT(r.kkt.stationarity, 1e-10);
    EXPECT_LT(r.kkt.primal, 1e-10);
    EXPECT_LT(r.kkt.complementarity, 1e-10);
  }
}

TEST(DenseQP, WarmStartReducesIterationsAndKeepsSolution) {
  std::mt19937 g(2);
  const Index n = 20, nc = 40;
  MatX M = randn(n, n, g);
  MatX H = M * M.transpose() + MatX::Identity(n, n);
  MatX G = randn(nc, n, g);
  VecX f = 10.0 * randn(n, 1, g);
  VecX x0 = randn(n, 1, g);
  VecX lo = G * x0 - VecX::Constant(nc, 0.3), up = G * x0 + VecX::Constant(nc, 0.3);
  DenseQP qp(H, G);
  QPResult cold = qp.solve(f, lo, up);
  QPResult warm = qp.solve(f, lo, up, cold.active);
  ASSERT_EQ(warm.status, QPStatus::Solved);
  EXPECT_LT((warm.x - cold.x).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_GT(cold.iterations, warm.iterations);
}

TEST(DenseQP, PrimalDualMatchesDualActiveSet) {
  std::mt19937 g(4);
  QPSettings pd;
  pd.method = QPMethod::PrimalDualActiveSet;
  for (int trial = 0; trial < 10; ++trial) {
    const Index n = 30;
    // Box rows (the primal system) on odd trials, general rows (the dual system) on even ones.
    const bool box = trial % 2;
    MatX M = randn(n, 8, g);
    MatX H = M * M.transpose() + 1e-2 * MatX::Identity(n, n);
    MatX G = box ? MatX(MatX::Identity(n, n)) : randn(2 * n, n, g);
    VecX f = 5.0 * randn(n, 1, g);
    VecX lo = VecX::Constant(G.rows(), -1.0), up = VecX::Constant(G.rows(), 1.0);
    DenseQP a(H, G, pd), b(H, G);
    QPResult ra = a.solve(f, lo, up), rb = b.solve(f, lo, up);
    ASSERT_EQ(ra.status, QPStatus::Solved);
    ASSERT_EQ(rb.status, QPStatus::Solved);
    EXPECT_GT(ra.active.size(), 0u);  // with or without the fallback: the same minimiser
    EXPECT_LT((ra.x - rb.x).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT(ra.kkt.stationarity, 1e-9);
    EXPECT_LT(ra.kkt.primal, 1e-9);
    EXPECT_LT(ra.kkt.complementarity, 1e-9);
  }
}

TEST(DenseQP, InfeasibleAndBadInput) {
  MatX H = MatX::Identity(2, 2);
  MatX G(3, 2);
  G << 1, 1, 1, 0, 0, 1;
  VecX lo(3), up(3);
  lo << 2, -kInf, -kInf;
  up << kInf, 0.5, 0.5;
  DenseQP qp(H, G);
  EXPECT_EQ(qp.solve(VecX::Zero(2), lo, up).status, QPStatus::Infeasible);
  MatX bad = H;
  bad(0, 0) = -1;
  EXPECT_THROW(DenseQP(bad, G), NotPositiveDefinite);
  EXPECT_THROW(qp.solve(VecX::Zero(3), lo, up), InvalidArgument);
}

TEST(Condensed, MatchesExplicitPrediction) {
  std::mt19937 g(3);
  const Index N = 5, m = 2, p = 3, Nh = 4;
  MatX A = 0.3 * randn(N, N, g), B = randn(N, m, g), C = randn(p, N, g);
  MPCWeights w{MatX::Identity(p, p), 2 * MatX::Identity(p, p), 0.1 * MatX::Identity(m, m),
               0.05 * MatX::Identity(m, m)};
  MPCConstraints c;
  c.u_min = VecX::Constant(m, -1);
  c.u_max = VecX::Constant(m, 1);
  c.du_max = VecX::Constant(m, 0.2);
  c.E = randn(1, N, g);
  c.F = randn(1, m, g);
  c.b = VecX::Constant(1, 2.0);
  CondensedMPC cm = condense(A, B, C, w, c, Nh);
  // Cost of a random U by simulation equals ½UᵀHU + fᵀU + const: compare differences.
  VecX z0 = randn(N, 1, g), r = randn(p * Nh, 1, g), up = randn(m, 1, g);
  VecX f(m * Nh);
  cm.linear_term(z0, r, up, f);
  auto cost = [&](const VecX& U) {
    VecX z = z0, uprev = up;
    double J = 0;
    for (Index i = 0; i < Nh; ++i) {
      VecX u = U.segment(i * m, m);
      J += u.dot(w.R * u) + (u - uprev).dot(w.R_delta * (u - uprev));
      z = A * z + B * u;
      VecX e = C * z - r.segment(i * p, p);
      J += e.dot((i == Nh - 1 ? w.Q_terminal : w.Q) * e);
      uprev = u;
    }
    return J;
  };
  const VecX U0 = VecX::Zero(m * Nh);
  for (int t = 0; t < 5; ++t) {
    VecX U = randn(m * Nh, 1, g);
    const double quad = 0.5 * U.dot(cm.H * U) + f.dot(U);
    EXPECT_NEAR(cost(U) - cost(U0), quad, 1e-9 * std::max(1.0, std::abs(quad)));
  }
  // Polyhedral rows: E z_i + F u_i ≤ b ⇔ (G U)_row ≤ upper_row.
  VecX lo(cm.n_constraints()), upb(cm.n_constraints());
  cm.bounds(z0, up, true, lo, upb);
  VecX U = randn(m * Nh, 1, g);
  VecX z = z0;
  VecX GU = cm.G * U;
  for (Index i = 0; i < Nh; ++i) {
    const Index row = i * cm.rows_per_stage + cm.poly_offset;
    const double lhs = (c.E * z + c.F * U.segment(i * m, m))[0];
    EXPECT_NEAR(lhs - c.b[0], GU[row] - upb[row], 1e-10);
    z = A * z + B * U.segment(i * m, m);
  }
}

TEST(SparseMPC, EqualsDenseForm) {
  std::mt19937 g(4);
  const Index N = 6, m = 2, p = 2, Nh = 8;
  MatX A = randn(N, N, g);
  A *= 0.9 / Eigen::EigenSolver<MatX>(A).eigenvalues().cwiseAbs().maxCoeff();
  MatX B = randn(N, m, g), C = randn(p, N, g);
  MPCWeights w{MatX::Identity(p, p), MatX::Identity(p, p), 0.01 * MatX::Identity(m, m),
               0.01 * MatX::Identity(m, m)};
  MPCConstraints c;
  c.u_min = VecX::Constant(m, -0.3);
  c.u_max = VecX::Constant(m, 0.3);
  c.du_max = VecX::Constant(m, 0.1);
  MPCController dense(condense(A, B, C, w, c, Nh));
  SparseMPC sparse(A, B, C, w, c, Nh);
  VecX z0 = 2 * randn(N, 1, g), r = 3 * randn(p * Nh, 1, g), up = VecX::Zero(m);
  const QPResult& rd = dense.solve(z0, r, up, true);
  SparseMPCResult rs = sparse.solve(z0, r, up, true);
  ASSERT_EQ(rd.status, QPStatus::Solved);
  ASSERT_EQ(rs.status, QPStatus::Solved);
  EXPECT_FALSE(rd.active.empty());
  EXPECT_TRUE(rs.polished) << "iterations " << rs.iterations << " gap " << rs.gap;
  EXPECT_LT((rd.x - rs.U).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(DARE, ResidualAndStabilizability) {
  std::mt19937 g(5);
  const Index N = 8, m = 2;
  MatX A = randn(N, N, g);
  A *= 1.2 / Eigen::EigenSolver<MatX>(A).eigenvalues().cwiseAbs().maxCoeff();
  MatX B = randn(N, m, g);
  DAREResult r = solve_dare(A, B, MatX::Identity(N, N), MatX::Identity(m, m), true, true);
  EXPECT_LT(r.residual, 1e-12);
  EXPECT_LT(r.closed_loop_radius, 1.0);
  MatX Au = MatX::Zero(2, 2);
  Au(0, 0) = 1.5;
  Au(1, 1) = 0.5;
  MatX Bu(2, 1);
  Bu << 0, 1;
  EXPECT_FALSE(is_stabilizable(Au, Bu));
  EXPECT_THROW(solve_dare(Au, Bu, MatX::Identity(2, 2), MatX::Identity(1, 1)), InvalidArgument);
}

// Q without weight on the unstable mode 2 of A = diag(2, 0.5), B = I: the stabilising solution
// has P11 = 3 (p = 4p − 4p²/(1 + p)), K11 = 2p/(1 + p) = 1.5, closed-loop eigenvalue 0.5.
TEST(DARE, UnweightedUnstableModeGetsTheStabilisingSolution) {
  MatX A = MatX::Zero(2, 2), Q = MatX::Zero(2, 2);
  A(0, 0) = 2.0;
  A(1, 1) = 0.5;
  Q(1, 1) = 1.0;
  const MatX I = MatX::Identity(2, 2);
  DAREResult r = solve_dare(A, I, Q, I, true, true);
  EXPECT_NEAR(r.P(0, 0), 3.0, 1e-10);
  EXPECT_NEAR(r.K(0, 0), 1.5, 1e-10);
  EXPECT_NEAR(r.closed_loop_radius, 0.5, 1e-10);
  EXPECT_LT(r.residual, 1e-12);
  A(0, 0) = 1.0;  // on the unit circle: no stabilising solution exists
  EXPECT_THROW(solve_dare(A, I, Q, I), InvalidArgument);
  EXPECT_TRUE(is_stabilizable(1e10 * I, I));
}
