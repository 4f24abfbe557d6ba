// The rate-based Newton convergence test (softkoop/rod/implicit_convergence.hpp) on iterations of
// a known rate, and the implicit midpoint with it on the muscle arm against a tightly converged
// run.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <sstream>

#include "softkoop/rod/implicit.hpp"
#include "softkoop/rod/implicit_convergence.hpp"
#include "rod_implicit_arm.hpp"

using namespace softkoop::rod;
using Verdict = NewtonConvergence::Verdict;

namespace {

// The scalar fixed-point iteration x ← θ·x + c in units of the tolerance: its root is
// c/(1 − θ), its updates contract at exactly θ, and after an update δ the error left is
// exactly θ/(1 − θ)·|δ|. Returns the verdict and the true error (in tolerances) when the test
// stops, the error one iteration earlier and the iterations.
struct Outcome {
  Verdict verdict = Verdict::Continue;
  double error = 0.0, error_before = 0.0;
  int iterations = 0;
};

Outcome iterate(NewtonConvergence& test, double theta, double x0, double c, int allowance) {
  const double root = c / (1.0 - theta);
  double x = x0;
  Outcome run;
  test.start();
  for (int k = 0; k < 1000; ++k) {
    const double next = theta * x + c;
    run.error_before = std::abs(x - root);
    const Verdict v = test.judge(std::abs(next - x), allowance);
    x = next;
    if (v != Verdict::Continue) {
      run.verdict = v;
      run.error = std::abs(x - root);
      run.iterations = test.iterations();
      return run;
    }
  }
  return run;
}

}  // namespace

TEST(NewtonConvergence, StopsAtTheToleranceOnAKnownRate) {
  for (double theta : {0.02, 0.3, 0.6, 0.9}) {
    NewtonConvergence test(0.01, 1000);
    const Outcome run = iterate(test, theta, 0.0, 1e6, 1000);
    ASSERT_EQ(run.verdict, Verdict::Converged) << theta;
    // within the tolerance when it stops, and not one iteration late: the iterate before the
    // last update was still outside it
    EXPECT_LE(run.error, 1.0 * (1 + 1e-9)) << theta;
    EXPECT_GT(run.error_before, 1.0) << theta;
    EXPECT_NEAR(test.rate(), theta, 1e-9 * theta);
  }
}

TEST(NewtonConvergence, PredictsTheIterationsItNeedsAndFailsBeyondTheAllowance) {
  // θ = 1/2: η = 1, and from an error of 2^20 tolerances the test needs the error down by 2^20
  NewtonConvergence test(0.01, 1000);
  test.start();
  ASSERT_EQ(test.judge(std::ldexp(1.0, 21), 100), Verdict::Continue);  // no rate yet
  ASSERT_EQ(test.judge(std::ldexp(1.0, 20), 100), Verdict::Continue);
  EXPECT_EQ(test.predicted_iterations(), 20);
  int more = 0;
  Verdict v = Verdict::Continue;
  for (int e = 19; v == Verdict::Continue; --e, ++more) v = test.judge(std::ldexp(1.0, e), 100);
  EXPECT_EQ(v, Verdict::Converged);
  EXPECT_EQ(more, 20);  // as predicted: the error η·‖δ‖ = 2^(20 − more) reaches 1
  // with an allowance below the need the attempt fails at once, as it does past the hard cap
  test.start();
  test.judge(std::ldexp(1.0, 21), 19);
  EXPECT_EQ(test.judge(std::ldexp(1.0, 20), 19), Verdict::Failed);
  NewtonConvergence capped(0.01, 10);
  capped.start();
  capped.judge(std::ldexp(1.0, 21), 100);
  EXPECT_EQ(capped.judge(std::ldexp(1.0, 20), 100), Verdict::Failed);
}

TEST(NewtonConvergence, FailsWithoutContractionAndOnNonFiniteNorms) {
  NewtonConvergence test(0.1, 30);
  Outcome run = iterate(test, 1.5, 0.0, 1e3, 30);
  EXPECT_EQ(run.verdict, Verdict::Failed);
  EXPECT_EQ(run.iterations, 2);  // the first rate shows it
  test.start();
  EXPECT_EQ(test.judge(std::numeric_limits<double>::quiet_NaN(), 30), Verdict::Failed);
  test.start();
  test.judge(10.0, 30);
  EXPECT_EQ(test.judge(std::numeric_limits<double>::infinity(), 30), Verdict::Failed);
  // an update within tolerance that no longer contracts is the round-off floor: converged.
  // After a slow attempt (θ = 0.9, η = 9) a first update of 0.6 tolerances is not accepted
  // (9^0.8·0.6 ≈ 3.2), and a second, larger one within tolerance ends the attempt.
  iterate(test, 0.9, 0.0, 1e3, 1000);
  test.start();
  EXPECT_EQ(test.judge(0.6, 30), Verdict::Continue);
  EXPECT_EQ(test.judge(0.7, 30), Verdict::Converged);
  test.start();
  EXPECT_EQ(test.judge(2.0, 30), Verdict::Continue);
  EXPECT_EQ(test.judge(2.5, 30), Verdict::Failed);  // growing and outside the tolerance
}

TEST(NewtonConvergence, AlternatingRatiosAreSmoothedNotMistakenForDivergence) {
  // ratios 0.02 and 0.9 in turn (a max norm led by different components): the geometric mean
  // sqrt(0.018) ≈ 0.13 is the rate, so the iteration continues and converges
  NewtonConvergence test(0.1, 30);
  test.start();
  double norm = 1e8;
  Verdict v = test.judge(norm, 30);
  for (int k = 0; v == Verdict::Continue; ++k) {
    norm *= k % 2 == 0 ? 0.02 : 0.9;
    v = test.judge(norm, 30);
  }
  EXPECT_EQ(v, Verdict::Converged);
  EXPECT_NEAR(test.rate(), std::sqrt(0.02 * 0.9), 1e-12);
}

TEST(NewtonConvergence, TheFirstUpdateIsJudgedWithTheLastAttemptsRate) {
  NewtonConvergence test(0.1, 30);
  iterate(test, 0.01, 0.0, 1e6, 30);  // η ≈ 0.0101, floored to 0.1
  test.start();
  // 0.1^0.8 · 5 ≈ 0.79 <= 1: accepted after one iteration
  EXPECT_EQ(test.judge(5.0, 30), Verdict::Converged);
  EXPECT_EQ(test.iterations(), 1);
  test.start();
  EXPECT_EQ(test.judge(7.0, 30), Verdict::Continue);  // 0.158 · 7 > 1
}

TEST(ImplicitMidpoint, RateTestKeepsTheArmWithinToleranceOfATightlyConvergedRun) {
  // The clamped muscle arm at u = 0.3 for 0.2 s at dt = 5e-3 s, where the iteration at the
  // release contracts slowly (a contraction factor well below one but far from zero): with the
  // rate test no step is halved, and the end state agrees with a run converged 1000x tighter to
  // the Newton tolerance's effect on the
  // positions (atol 1e-6 m/s on Δv, h·atol/2 = 2.5e-9 m per step, 40 steps).
  const double dt = 5e-3;
  ImplicitOptions tolerant, strict;
  strict.atol = 1e-9;
  strict.rtol = 1e-12;
  ImplicitStats loose, tight;
  const Field3 x = softkoop::rod::testing::implicit_arm_end_positions(20, dt, 0.2, tolerant, loose);
  const Field3 x_ref =
      softkoop::rod::testing::implicit_arm_end_positions(20, dt, 0.2, strict, tight);
  EXPECT_EQ(loose.rejected, 0);
  EXPECT_EQ(tight.rejected, 0);
  EXPECT_EQ(loose.steps, 40);
  const double diff = (x - x_ref).cwiseAbs().maxCoeff();
  EXPECT_LT(diff, 40 * 0.5 * dt * 1e-6) << diff;
  EXPECT_LT(loose.newton, tight.newton);
  std::ostringstream os;
  os << diff << " m; iterations " << loose.newton << " / " << tight.newton;
  ::testing::Test::RecordProperty("end_position_diff", os.str());
}
