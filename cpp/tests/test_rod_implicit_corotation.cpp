// The co-rotated reuse of the implicit midpoint's Jacobian (ImplicitOptions::corotated_jacobian,
// docs/implicit.md "Co-rotated reuse"): the Jacobian of a rigidly rotated rod is the rotated
// Jacobian T·J·Tᵀ, and reusing a factor that way leaves the solution as it was (to the Newton
// tolerance) while the arm needs fewer Jacobians and iterations.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "softkoop/detail/rod_rotation_kernels.hpp"
#include "softkoop/linalg/banded_lu.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/implicit.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_implicit_arm.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

// A free arm rod (no constraint: a rigid rotation of it is again a state of the same system)
// with an isotropic damper, bent and moving: directors turned element by element, nodes moved
// off the line, random rates.
RodSystem free_bent_rod(int n, unsigned seed) {
  RodSystem s;
  s.add_rod(arm_rod_spec(n));
  s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                      s.rods()[0], DampingProtocol::DampingConstant, 1.2732, 0.0, 1e-3));
  s.finalize();
  Rod& r = s.rods()[0];
  std::mt19937 gen(seed);
  std::normal_distribution<double> nd;
  for (int k = 0; k < n; ++k) {
    double q[9];
    for (int j = 0; j < 9; ++j) q[j] = r.director(j, k);
    const double w[3] = {0.2 * nd(gen), 0.2 * nd(gen), 0.2 * nd(gen)};
    rotate_in_place(q, 1.0, w);
    for (int j = 0; j < 9; ++j) r.director(j, k) = q[j];
  }
  for (int i = 0; i < n + 1; ++i)
    for (int c = 0; c < 3; ++c) {
      r.position(c, i) += 0.003 * nd(gen);
      r.velocity(c, i) = 0.5 * nd(gen);
    }
  for (int k = 0; k < n; ++k)
    for (int c = 0; c < 3; ++c) r.omega(c, k) = 2.0 * nd(gen);
  return s;
}

// x ← R·x (lab vectors), Q ← Q·Rᵀ (the directors' rows are lab vectors) for the whole rod
void rotate_rigidly(Rod& r, const Mat3R& R) {
  for (int i = 0; i < r.n_nodes(); ++i) {
    r.position.col(i) = R * Vec3(r.position.col(i));
    r.velocity.col(i) = R * Vec3(r.velocity.col(i));
  }
  for (int k = 0; k < r.n_elems; ++k) {
    Mat3R Q;
    for (int j = 0; j < 9; ++j) Q(j / 3, j % 3) = r.director(j, k);
    const Mat3R Qr = Q * R.transpose();
    for (int j = 0; j < 9; ++j) r.director(j, k) = Qr(j / 3, j % 3);
  }
}

Eigen::MatrixXd to_dense(const linalg::BandedLU& jac, int n) {
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      if (jac.in_band(i, j)) out(i, j) = jac.at(i, j);
  return out;
}

}  // namespace

TEST(ImplicitCorotation, TheJacobianOfARotatedRodIsTheRotatedJacobian) {
  const int n = 8;
  RodSystem s = free_bent_rod(n, 7u);
  ImplicitMidpoint im(s);
  const int N = im.n_unknowns();
  std::mt19937 gen(3);
  std::normal_distribution<double> nd;
  std::vector<double> z(N);
  for (double& v : z) v = 0.02 * nd(gen);
  const double h = 2e-3;
  im.set_base();
  linalg::BandedLU jac;
  im.jacobian(z.data(), h, jac);
  const Eigen::MatrixXd J = to_dense(jac, N);

  // a large rotation, as the arm's elements make over the life of a factor
  Mat3R R;
  {
    double q[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const double w[3] = {0.5, -0.8, 0.3};
    rotate_in_place(q, 1.0, w);
    for (int j = 0; j < 9; ++j) R(j / 3, j % 3) = q[j];
  }
  RodSystem s2 = free_bent_rod(n, 7u);
  rotate_rigidly(s2.rods()[0], R);
  ImplicitMidpoint im2(s2);
  Eigen::MatrixXd T = Eigen::MatrixXd::Identity(N, N);
  for (int i = 0; i < n + 1; ++i) T.block<3, 3>(6 * i, 6 * i) = R;
  Eigen::VectorXd zr = T * Eigen::Map<Eigen::VectorXd>(z.data(), N);
  im2.set_base();
  im2.jacobian(zr.data(), h, jac);
  const Eigen::MatrixXd J2 = to_dense(jac, N);
  const Eigen::MatrixXd corotated = T * J * T.transpose();
  const double scale = J.cwiseAbs().maxCoeff();
  // the forward differences' own error (relative kFdStep) bounds the agreement; the unrotated
  // Jacobian is far off, which is what the reuse corrects
  EXPECT_LT((J2 - corotated).cwiseAbs().maxCoeff(), 1e-5 * scale);
  EXPECT_GT((J2 - J).cwiseAbs().maxCoeff(), 1e-2 * scale);
}

TEST(ImplicitCorotation, ReuseKeepsTheSolutionAndSavesJacobiansOnTheArm) {
  // The clamped muscle arm at u = 0.3, 0.2 s at dt = 2e-3 s, with and without the co-rotated
  // reuse: both solve the same midpoint equations to the Newton tolerance (atol 1e-6 m/s per
  // step on Δv moves a node by well under a micrometre over the run).
  ImplicitOptions corotated, as_built;
  as_built.corotated_jacobian = false;
  ImplicitStats on, off;
  const Field3 x_on = implicit_arm_end_positions(20, 2e-3, 0.2, corotated, on);
  const Field3 x_off = implicit_arm_end_positions(20, 2e-3, 0.2, as_built, off);
  EXPECT_LT((x_on - x_off).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_EQ(on.rejected, 0);
  EXPECT_LT(2 * on.jacobians, off.jacobians) << on.jacobians << " vs " << off.jacobians;
  EXPECT_LT(on.residuals, off.residuals) << on.residuals << " vs " << off.residuals;
  ::testing::Test::RecordProperty("jacobians_on_off",
                                  std::to_string(on.jacobians) + "/" + std::to_string(off.jacobians));
}
