// The Rosenbrock-W integrator of the implicit stepper (ImplicitOptions::RosenbrockW,
// cpp/src/rod/implicit_rosenbrock.cpp): second order in dt on the damped muscle arm, with a
// fresh matrix per step and with one kept for the whole run (a W-method), and its error cases.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/implicit.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

constexpr int kElems = 10;

/// The damped muscle arm with every input held at u = 0.3, for steps of dt.
RodSystem bent_arm(double dt) {
  double u[10];
  for (double& v : u) v = 0.3;
  return clamped_muscle_arm(kElems, 80.0, dt, u);
}

/// Rosenbrock-W options with the error tolerances atol_q, atol_p and rtol = 0.
ImplicitOptions rosenbrock_options(double atol_q, double atol_p) {
  ImplicitOptions opt;
  opt.integrator = ImplicitOptions::Integrator::RosenbrockW;
  opt.rosenbrock_atol_q = atol_q;
  opt.rosenbrock_atol_p = atol_p;
  opt.rosenbrock_rtol = 0.0;
  return opt;
}

/// Tip positions of the damped muscle arm (u = 0.3) after each of 5 samples of 0.01 s.
std::vector<Vec3> tip_path(double dt, const ImplicitOptions& opt) {
  RodSystem s = bent_arm(dt);
  ImplicitMidpoint im(s, opt);
  std::vector<Vec3> path;
  for (int i = 0; i < 5; ++i) {
    im.advance(0.01, dt);
    path.push_back(s.rods()[0].position.col(kElems));
  }
  return path;
}

double max_distance(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  double e = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) e = std::max(e, (a[i] - b[i]).norm());
  return e;
}

/// Advances `im` by `span` and expects SimulationDiverged at its first step (t = 0) on rod 0,
/// its message containing `what`.
void expect_diverged_at_start(ImplicitMidpoint& im, double span, double dt,
                              const std::string& what) {
  try {
    im.advance(span, dt);
    FAIL() << "expected SimulationDiverged";
  } catch (const SimulationDiverged& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(what), std::string::npos) << m;
    EXPECT_NE(m.find("rod 0"), std::string::npos) << m;
    EXPECT_NE(m.find("t = 0 s"), std::string::npos) << m;
  }
}

}  // namespace

TEST(RosenbrockW, SecondOrderInDtWithAFreshOrAFrozenMatrix) {
  // Steps near the explicit limit (no mode far beyond 1/h), 0.05 s: there a W-method is second
  // order whatever its matrix. With a fresh matrix per step the error falls 4x per halving;
  // with the matrix of the initial state kept for the whole run (up to 4000 steps of a rod
  // that bends far from it) the order over two halvings stays near 2 (a first-order method
  // gives 1), the second halving already below 4x: the frozen matrix's error terms are of
  // higher order in h but large. Reference: the midpoint rule at dt/32.
  const double dt = 5e-5;
  const std::vector<Vec3> ref = tip_path(dt / 32, {});
  for (int refresh : {1, 1000000}) {
    ImplicitOptions opt;
    opt.integrator = ImplicitOptions::Integrator::RosenbrockW;
    opt.rosenbrock_refresh = refresh;
    const double e1 = max_distance(tip_path(dt, opt), ref);
    const double e2 = max_distance(tip_path(dt / 2, opt), ref);
    const double e4 = max_distance(tip_path(dt / 4, opt), ref);
    EXPECT_GT(e4, 0.0);
    if (refresh == 1) {
      EXPECT_NEAR(e1 / e2, 4.0, 0.6) << e1 << " " << e2;
      EXPECT_NEAR(e2 / e4, 4.0, 0.6) << e2 << " " << e4;
    } else {
      EXPECT_NEAR(std::log2(e1 / e4) / 2.0, 2.0, 0.3) << e1 << " " << e2 << " " << e4;
    }
  }
}

TEST(RosenbrockW, RefusesSeveralRodsNamingTheIntegrator) {
  RodSystem two;
  for (int i = 0; i < 2; ++i) two.add_rod(arm_rod_spec(4));
  two.finalize();
  ImplicitOptions opt;
  opt.integrator = ImplicitOptions::Integrator::RosenbrockW;
  try {
    ImplicitMidpoint im(two, opt);
    FAIL() << "expected NotImplemented";
  } catch (const NotImplemented& e) {
    EXPECT_NE(std::string(e.what()).find("integrator='rosenbrock'"), std::string::npos) << e.what();
  }
}

TEST(RosenbrockW, AnErrorEstimateAboveOneShrinksTheStepAndRaisesBelowTheMinimum) {
  // Tolerances 2000x below the defaults, far below the first-order error of a step of dt on the
  // bending arm: the steps of dt fail with a fresh matrix. With room to shrink, the steps are halved (counted as rejected) and
  // the run stays finite; without it (min_dt_fraction = 1) the first step raises, naming the
  // estimate, the rod and the time.
  const double dt = 1e-3;
  ImplicitOptions opt = rosenbrock_options(1e-7, 1e-4);
  {
    RodSystem s = bent_arm(dt);
    ImplicitMidpoint im(s, opt);
    im.advance(0.002, dt);
    EXPECT_GT(im.stats().rejected, 0);
    EXPECT_LT(im.stats().min_dt, dt);
    EXPECT_LE(im.stats().max_error, 1.0);
    EXPECT_TRUE(s.rods()[0].position.allFinite());
  }
  opt.min_dt_fraction = 1.0;
  RodSystem s = bent_arm(dt);
  ImplicitMidpoint im(s, opt);
  expect_diverged_at_start(im, 0.002, dt, "error estimate");
  EXPECT_EQ(im.stats().steps, 0);
}

TEST(RosenbrockW, ANonFiniteErrorEstimateRaisesAtOnceNamingIt) {
  // An absolute tolerance of 1e-300 on positions and rotations (rtol 0): the state stays
  // finite, the weighted norm of the estimate overflows to +inf. Halving cannot repair a
  // non-finite estimate, so the first step raises without a rejection, naming the estimate,
  // the rod and the time.
  const double dt = 1e-3;
  RodSystem s = bent_arm(dt);
  ImplicitMidpoint im(s, rosenbrock_options(1e-300, ImplicitOptions().rosenbrock_atol_p));
  expect_diverged_at_start(im, 0.002, dt, "non-finite error estimate");
  EXPECT_EQ(im.stats().rejected, 0);
  EXPECT_EQ(im.stats().steps, 0);
  EXPECT_TRUE(s.rods()[0].position.allFinite());
}
