// The implicit midpoint stepper (softkoop/rod/implicit.hpp): the coloured forward-difference Jacobian against uncoloured forward and central ones,
// second-order convergence in dt, bounded energy error of the undamped rule at a step far
// beyond the explicit limit, an analytic static equilibrium, and its error cases.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "softkoop/common/errors.hpp"
#include "softkoop/linalg/banded_lu.hpp"
#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/implicit.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

constexpr double kPi = 3.14159265358979323846;

/// The steel cantilever of the presets: L = 0.4 m, r = 1.2 mm, E = 207 GPa, ρ = 8000 kg/m³,
/// G = E/3, clamped at x = 0, gravity along −z; optionally a uniform damper (rate gamma).
RodSystem steel_cantilever(int n, double gamma = 0.0, double dt = 1e-4) {
  RodSystem s;
  s.add_rod(straight_rod_spec(n, Vec3::Zero(), Vec3(1, 0, 0), Vec3(0, 0, 1), 0.4,
                              VecX::Constant(1, 1.2e-3), VecX::Constant(1, 8000.0), 207e9,
                              207e9 / 3, 27.0 / 28.0));
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0, 0, -9.81)));
  if (gamma > 0)
    s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(s.rods()[0], DampingProtocol::Uniform,
                                                             gamma, 0.0, dt));
  s.finalize();
  return s;
}

double total_energy(const RodSystem& s, const Vec3& g) {
  const Rod& r = s.rods()[0];
  double pot = 0.0;
  for (int i = 0; i < r.n_nodes(); ++i) pot -= r.mass[i] * g.dot(Vec3(r.position.col(i)));
  return r.translational_energy() + r.rotational_energy() + r.bending_energy() + r.shear_energy() +
         pot;
}

}  // namespace

namespace {

/// The uncoloured finite-difference Jacobian ∂G/∂z at z, one column per residual (forward,
/// with the stepper's own step rule: the reference for the coloured ones) or per pair of
/// residuals (central, a more accurate derivative).
Eigen::MatrixXd dense_jacobian(ImplicitMidpoint& im, const std::vector<double>& z, double h,
                               bool central) {
  const int N = im.n_unknowns();
  Eigen::MatrixXd out(N, N);
  std::vector<double> zp = z, rp(N), rm(N);
  if (!central) im.residual(zp.data(), h, rm.data());
  for (int j = 0; j < N; ++j) {
    const double eps = (central ? 1e-6 : ImplicitMidpoint::kFdStep) * (1.0 + std::abs(z[j]));
    zp[j] = z[j] + eps;
    im.residual(zp.data(), h, rp.data());
    if (central) {
      zp[j] = z[j] - eps;
      im.residual(zp.data(), h, rm.data());
    }
    zp[j] = z[j];
    for (int i = 0; i < N; ++i) out(i, j) = (rp[i] - rm[i]) / (central ? 2 * eps : eps);
  }
  return out;
}

}  // namespace

TEST(ImplicitMidpoint, ColouredJacobianMatchesDenseDifferences) {
  // The damped muscle arm with a bent state, so that every coupling term is exercised.
  const int n = 12;
  double u[10] = {0.3, -0.2, 0.5, 0.1, -0.4, 0.2, 0.1, -0.3, 0.4, 0.0};
  RodSystem s = clamped_muscle_arm(n, 10.0, 1e-3, u);
  s.steps(1e-4, 300);  // bend it
  ImplicitMidpoint im(s);
  const int N = im.n_unknowns();
  ASSERT_EQ(N, 6 * n + 3);
  im.set_base();
  std::mt19937 gen(5);
  std::normal_distribution<double> nd;
  std::vector<double> z(N);
  for (double& v : z) v = 0.05 * nd(gen);
  const double h = 1e-3;
  linalg::BandedLU jac;
  im.jacobian(z.data(), h, jac);
  const Eigen::MatrixXd dense = dense_jacobian(im, z, h, false);
  const Eigen::MatrixXd central = dense_jacobian(im, z, h, true);
  double worst = 0.0, scale = 0.0, outside = 0.0, truncation = 0.0;
  for (int j = 0; j < N; ++j) {
    for (int i = 0; i < N; ++i) {
      const double d = dense(i, j);
      scale = std::max(scale, std::abs(d));
      if (jac.in_band(i, j)) {
        worst = std::max(worst, std::abs(d - jac.at(i, j)));
        truncation = std::max(truncation, std::abs(central(i, j) - jac.at(i, j)));
      } else {
        outside = std::max(outside, std::abs(d));
      }
    }
  }
  EXPECT_GT(scale, 1.0);
  EXPECT_LT(worst, 1e-6 * scale) << "coloured Jacobian differs from the dense one";
  // the forward difference's truncation error is of the order of its relative step
  EXPECT_LT(truncation, 100 * ImplicitMidpoint::kFdStep * scale)
      << "the forward-difference Jacobian is far from the central-difference one";
  ::testing::Test::RecordProperty("forward_vs_central", std::to_string(truncation / scale));
  ::testing::Test::RecordProperty("coloured_vs_dense", std::to_string(worst / scale));
  EXPECT_EQ(outside, 0.0) << "the residual couples unknowns beyond the half bandwidth";
}

TEST(ImplicitMidpoint, SecondOrderInDt) {
  // The damped muscle arm (u = 0.3 on every spline point) over 0.2 s: the largest tip error
  // over 20 samples for dt, dt/2, dt/4 against a dt/32 reference. A second-order scheme divides
  // the error by ≈ 4 per halving.
  const int n = 10;
  double u[10];
  for (double& v : u) v = 0.3;
  auto tip_path = [&](double dt) {
    RodSystem s = clamped_muscle_arm(n, 80.0, dt, u);
    ImplicitMidpoint im(s);
    std::vector<Vec3> path;
    for (int i = 0; i < 20; ++i) {
      im.advance(0.01, dt);
      path.push_back(s.rods()[0].position.col(n));
    }
    EXPECT_EQ(im.stats().rejected, 0) << "dt = " << dt;
    return path;
  };
  // (at dt = 2e-3 s the ratio is still ≈ 3.2: the arm's stiff shear modes, ω ≈ 2e3 rad/s, are
  // resolved from dt ≈ 5e-4 s on)
  const double dt = 5e-4;
  const std::vector<Vec3> ref = tip_path(dt / 32);
  auto err = [&](double h) {
    const std::vector<Vec3> p = tip_path(h);
    double e = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i) e = std::max(e, (p[i] - ref[i]).norm());
    return e;
  };
  const double e1 = err(dt), e2 = err(dt / 2), e4 = err(dt / 4);
  EXPECT_GT(e4, 0.0);
  EXPECT_NEAR(e1 / e2, 4.0, 0.6) << e1 << " " << e2;
  EXPECT_NEAR(e2 / e4, 4.0, 0.6) << e2 << " " << e4;
}

TEST(ImplicitMidpoint, UndampedEnergyStaysBoundedFarBeyondTheExplicitLimit) {
  // dt = 1e-4 s is ~250x the explicit limit of this rod; the midpoint rule is symmetric, so the
  // energy error oscillates without drift over 10 periods of the first mode (~0.94 s).
  RodSystem s = steel_cantilever(20);
  const Vec3 g(0, 0, -9.81);
  ASSERT_LT(s.stable_dt(), 1e-6);
  ImplicitMidpoint im(s);
  im.refresh_workspace();
  const double e0 = total_energy(s, g);
  // energy scale: the gravitational work of the static sag, |E_pot| at the lowest point
  im.advance(0.047, 1e-4);  // half a period: near the lowest point
  im.refresh_workspace();
  const double swing =
      std::abs(s.rods()[0].translational_energy()) + std::abs(s.rods()[0].bending_energy());
  ASSERT_GT(swing, 0.0);
  double worst_early = 0.0, worst_late = 0.0;
  for (int i = 0; i < 200; ++i) {
    im.advance(0.005, 1e-4);
    im.refresh_workspace();
    const double err = std::abs(total_energy(s, g) - e0) / swing;
    (i < 100 ? worst_early : worst_late) = std::max(i < 100 ? worst_early : worst_late, err);
  }
  EXPECT_LT(worst_early, 1e-2);
  EXPECT_LT(worst_late, 1e-2);
  EXPECT_LT(worst_late, 2.0 * worst_early + 1e-6) << "energy error drifts";
  EXPECT_EQ(im.stats().rejected, 0);
}

TEST(ImplicitMidpoint, AxialStretchMatchesTheDiscreteEquilibrium) {
  // A soft rod pulled by an end force and damped to rest: EA(e − 1)/e = F (test_physics.py).
  const double E = 1e7, r = 0.05, L = 1.0, F = 50.0;
  RodSystem s;
  s.add_rod(straight_rod_spec(10, Vec3::Zero(), Vec3(1, 0, 0), Vec3(0, 0, 1), L,
                              VecX::Constant(1, r), VecX::Constant(1, 1000.0), E, E / 3,
                              27.0 / 28.0));
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  s.add_interaction(std::make_unique<EndpointForces>(0, Vec3::Zero(), Vec3(F, 0, 0), 0.02));
  s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(s.rods()[0], DampingProtocol::Uniform,
                                                           300.0, 0.0, 1e-4));
  s.finalize();
  ImplicitMidpoint im(s);
  im.advance(0.4, 1e-3);
  const double EA = E * kPi * r * r;
  const double delta = s.rods()[0].position(0, 10) - L;
  EXPECT_NEAR(delta, L * (F / EA) / (1 - F / EA), 1e-6 * delta);
  EXPECT_LT(s.rods()[0].velocity.cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_DOUBLE_EQ(s.time(), 0.4);
}

namespace {

/// An L of two arm rods (n elements each, 0.5 m): rod 0 clamped at the origin along +z, rod 1
/// from its tip along +x, the two joined there by a FixedJoint (grid preset stiffnesses,
/// rest rotation from the initial frames), under gravity, undamped; optionally an end force
/// [N] along +z on the free end of rod 1.
RodSystem jointed_L(int n, double end_force = 0.0) {
  RodSystem s;
  const double L = 0.5, r = 0.05, E = 1e7;
  s.add_rod(arm_rod_spec(n, L), "upright");
  s.add_rod(
      straight_rod_spec(n, Vec3(0, 0, L), Vec3(1, 0, 0), Vec3(0, 1, 0), L, VecX::Constant(1, r),
                        VecX::Constant(1, 1000.0), E, E / 3, 27.0 / 28.0),
      "arm");
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  const JointEnd a = resolve_joint_end(s.rods(), 0, -1, "first");
  const JointEnd b = resolve_joint_end(s.rods(), 1, 0, "second");
  const double A = kPi * r * r, l_hat = L / n;
  s.add_interaction(std::make_unique<FixedJoint>(a, b, 0.25 * E * A / l_hat, 0.0,
                                                 0.25 * E * (A * A / (4 * kPi)) / l_hat, 0.0,
                                                 relative_rotation(s.rods(), a, b)));
  for (int i = 0; i < 2; ++i)
    s.add_interaction(std::make_unique<GravityForces>(i, Vec3(0, 0, -9.81)));
  if (end_force != 0.0)  // on the free end of rod 1
    s.add_interaction(
        std::make_unique<EndpointForces>(1, Vec3::Zero(), Vec3(0, 0, end_force), 1e-6));
  s.finalize();
  return s;
}

/// Positions of all nodes of all rods, one column per node.
std::vector<Vec3> all_nodes(const RodSystem& s) {
  std::vector<Vec3> out;
  for (const Rod& r : s.rods())
    for (int i = 0; i < r.n_nodes(); ++i) out.push_back(r.position.col(i));
  return out;
}

/// A forcing the implicit stepper does not know (it could read any state).
class OpaqueCoupling final : public Interaction {
 public:
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<OpaqueCoupling>(*this);
  }
  void apply(std::vector<Rod>&, double) override {}
  std::vector<int> rods() const override { return {0, 1}; }
  std::string name() const override { return "OpaqueCoupling"; }
};

}  // namespace

TEST(ImplicitMidpoint, SparseJacobianOfJoinedRodsMatchesDenseDifferences) {
  const int n = 6;
  RodSystem s = jointed_L(n);
  s.steps(1e-5, 3000);  // let it swing, so the joint's spring and couple are loaded
  ImplicitMidpoint im(s);
  ASSERT_TRUE(im.uses_sparse());
  const int N = im.n_unknowns();
  ASSERT_EQ(N, 2 * (6 * n + 3));
  EXPECT_LT(im.n_colours(), N / 2);  // colouring pays
  im.set_base();
  std::mt19937 gen(7);
  std::normal_distribution<double> nd;
  std::vector<double> z(N);
  for (double& v : z) v = 0.05 * nd(gen);
  const double h = 1e-3;
  const Eigen::SparseMatrix<double> jac = im.sparse_jacobian(z.data(), h);
  const Eigen::MatrixXd J = Eigen::MatrixXd(jac);
  Eigen::MatrixXd pattern = Eigen::MatrixXd::Zero(N, N);
  for (int j = 0; j < N; ++j)
    for (Eigen::SparseMatrix<double>::InnerIterator it(jac, j); it; ++it)
      pattern(it.row(), j) = 1.0;
  const Eigen::MatrixXd dense = dense_jacobian(im, z, h, false);
  const Eigen::MatrixXd central = dense_jacobian(im, z, h, true);
  double worst = 0.0, scale = 0.0, outside = 0.0, across = 0.0, truncation = 0.0;
  const int nb = 6 * n + 3;
  for (int j = 0; j < N; ++j) {
    for (int i = 0; i < N; ++i) {
      const double d = dense(i, j);
      scale = std::max(scale, std::abs(d));
      if (pattern(i, j) != 0.0) {
        worst = std::max(worst, std::abs(d - J(i, j)));
        truncation = std::max(truncation, std::abs(central(i, j) - J(i, j)));
      } else {
        outside = std::max(outside, std::abs(d));
      }
      if ((i < nb) != (j < nb)) across = std::max(across, std::abs(d));
    }
  }
  EXPECT_GT(scale, 1.0);
  EXPECT_GT(across, 1e-3 * scale) << "the joint should couple the two rods' blocks";
  EXPECT_LT(worst, 1e-6 * scale) << "coloured sparse Jacobian differs from the dense one";
  EXPECT_LT(truncation, 100 * ImplicitMidpoint::kFdStep * scale)
      << "the forward-difference Jacobian is far from the central-difference one";
  ::testing::Test::RecordProperty("forward_vs_central", std::to_string(truncation / scale));
  EXPECT_EQ(outside, 0.0) << "the residual couples unknowns outside the sparse pattern";
}

TEST(ImplicitMidpoint, JoinedRodsConvergeToTheExplicitEngineAtSecondOrder) {
  // 0.1 s of the swinging L: every node at dt, dt/2, dt/4 against the explicit engine at
  // 1e-6 s (its own error, O(1e-12) relative, is far below the implicit ones).
  const int n = 8;
  RodSystem ref_sys = jointed_L(n);
  ASSERT_GT(ref_sys.stable_dt(), 1e-6);
  ref_sys.steps(1e-6, 100000);
  const std::vector<Vec3> ref = all_nodes(ref_sys);
  auto err = [&](double dt) {
    RodSystem s = jointed_L(n);
    // Newton tolerance well below the discretisation error at dt/4 (the default leaves up to
    // ~atol·span/2 = 5e-8 m, comparable to it)
    ImplicitOptions opt;
    opt.atol = 1e-9;
    ImplicitMidpoint im(s, opt);
    im.advance(0.1, dt);
    EXPECT_EQ(im.stats().rejected, 0) << "dt = " << dt;
    EXPECT_DOUBLE_EQ(s.time(), 0.1);
    const std::vector<Vec3> p = all_nodes(s);
    double e = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i) e = std::max(e, (p[i] - ref[i]).norm());
    return e;
  };
  // The max-norm error at one time is irregular while the joint's and the shear modes are
  // under-resolved (ratios 4.8, 3.2 from dt = 2.5e-4 s): the order is fitted over four
  // halvings, and the last ratio, in the resolved regime, must be that of second order.
  const double dt = 2.5e-4;
  const double e1 = err(dt), e16 = err(dt / 16), e8 = err(dt / 8);
  ::testing::Test::RecordProperty("error_dt", std::to_string(e1));
  ::testing::Test::RecordProperty("error_dt_8", std::to_string(e8));
  ::testing::Test::RecordProperty("error_dt_16", std::to_string(e16));
  EXPECT_GT(e16, 0.0);
  EXPECT_LT(e1, 1e-5);  // the tip moves by ~0.05 m in 0.1 s
  EXPECT_NEAR(std::log2(e1 / e16) / 4.0, 2.0, 0.15) << e1 << " " << e16;
  EXPECT_NEAR(e8 / e16, 4.0, 0.6) << e8 << " " << e16;
}

TEST(ImplicitMidpoint, RefusesAnUnknownInteractionNamingIt) {
  // several rods and joints are supported ...
  RodSystem two = jointed_L(4);
  EXPECT_NO_THROW(ImplicitMidpoint{two});
  // ... an interaction the stepper does not know is not
  RodSystem s;
  for (int i = 0; i < 2; ++i) s.add_rod(arm_rod_spec(4));
  s.add_interaction(std::make_unique<OpaqueCoupling>());
  s.finalize();
  try {
    check_implicit_support(s);
    FAIL() << "expected NotImplemented";
  } catch (const NotImplemented& e) {
    EXPECT_NE(std::string(e.what()).find("OpaqueCoupling"), std::string::npos) << e.what();
  }
  // a joint tying the two ends of one rod together is a joint like any other
  RodSystem one;
  one.add_rod(arm_rod_spec(4));
  one.add_interaction(std::make_unique<FreeJoint>(JointEnd{0, 0, 0}, JointEnd{0, 4, 3}, 1e3, 1.0));
  one.finalize();
  ImplicitMidpoint im(one);
  EXPECT_TRUE(im.uses_sparse());
  im.advance(0.05, 1e-3);
  EXPECT_TRUE(one.rods()[0].position.allFinite());
}

TEST(ImplicitMidpoint, NewtonFailureOnJoinedRodsNamesTheRodOfTheLargestResidual) {
  RodSystem s = jointed_L(4, 1e300);
  ImplicitOptions opt;
  opt.min_dt_fraction = 1.0 / 8;
  ImplicitMidpoint im(s, opt);
  try {
    im.advance(0.01, 1e-3);
    FAIL() << "expected SimulationDiverged";
  } catch (const SimulationDiverged& e) {
    EXPECT_NE(std::string(e.what()).find("rod 1 ('arm')"), std::string::npos) << e.what();
    EXPECT_EQ(e.rod(), 1);
  }
}

TEST(ImplicitMidpoint, ANonFiniteResidualIsDivergenceNotConvergence) {
  // A NaN rate appearing mid-run, while the factored Jacobian of the earlier steps is still
  // reused, makes the residual NaN; the solve spreads it to every update, whose norm must then
  // fail the step (a max over comparisons alone skips NaNs: it would report 0, converged).
  RodSystem s = steel_cantilever(10);
  ImplicitOptions opt;
  opt.min_dt_fraction = 1.0 / 4;
  ImplicitMidpoint im(s, opt);
  im.advance(1e-3, 1e-4);
  ASSERT_EQ(im.stats().steps, 10);
  s.rods()[0].velocity(2, 5) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(im.advance(1e-3, 1e-4), SimulationDiverged);
  EXPECT_EQ(im.stats().steps, 10);
}

TEST(ImplicitMidpoint, NewtonFailureAtTheMinimumStepRaisesSimulationDiverged) {
  // A huge end force tears the soft rod apart within one step at every step size allowed.
  RodSystem s;
  s.add_rod(arm_rod_spec(6), "arm");
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  s.add_interaction(std::make_unique<EndpointForces>(0, Vec3::Zero(), Vec3(0, 0, 1e300), 1e-6));
  s.finalize();
  ImplicitOptions opt;
  opt.min_dt_fraction = 1.0 / 8;
  ImplicitMidpoint im(s, opt);
  try {
    im.advance(0.01, 1e-3);
    FAIL() << "expected SimulationDiverged";
  } catch (const SimulationDiverged& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'arm'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("residual"), std::string::npos) << msg;
    EXPECT_EQ(e.rod(), 0);
    EXPECT_GE(im.stats().rejected, 4);
  }
}
