// Front-end hooks (rod/frontend_hooks.hpp): HookForcing is applied once per dynamic stage in
// FIFO order with the native forcings, and advance() equals repeated RodSystem steps.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/frontend_hooks.hpp"

using namespace softkoop;
using namespace softkoop::rod;

namespace {

RodSpec arm_spec(int n) {
  VecX r = VecX::Constant(n, 0.05), rho = VecX::Constant(n, 1000.0);
  return straight_rod_spec(n, Vec3::Zero(), Vec3(0, 0, 1), Vec3(1, 0, 0), 1.0, r, rho, 1e7,
                           1e7 / 3.0, 27.0 / 28.0);
}

RodSystem clamped_arm(int n) {
  RodSystem sys;
  sys.add_rod(arm_spec(n));
  sys.add_constraint(0, std::make_unique<OneEndFixedBC>(sys.rods()[0]));
  return sys;
}

}  // namespace

TEST(ElasticaFrontend, HookForcingEqualsNativeGravity) {
  const Vec3 g(0.0, -9.81, -3.0);
  RodSystem native = clamped_arm(10);
  native.add_interaction(std::make_unique<GravityForces>(0, g));
  native.finalize();

  RodSystem hooked = clamped_arm(10);
  int calls = 0;
  std::vector<Rod>* rods = &hooked.rods();
  hooked.add_interaction(std::make_unique<HookForcing>(
      0,
      [&](double) {
        ++calls;
        Rod& r = (*rods)[0];
        for (int i = 0; i < r.n_nodes(); ++i) r.external_forces.col(i) += r.mass[i] * g;
      },
      "gravity hook"));
  hooked.finalize();

  advance(native, 200, 1e-4, FrontendStepper::PositionVerlet);
  advance(hooked, 200, 1e-4, FrontendStepper::PositionVerlet);
  EXPECT_EQ(calls, 200);  // one dynamic stage per PositionVerlet step
  const double moved = (native.rods()[0].position - arm_spec(10).positions).cwiseAbs().maxCoeff();
  EXPECT_GT(moved, 1e-6);
  EXPECT_EQ((native.rods()[0].position - hooked.rods()[0].position).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_DOUBLE_EQ(native.time(), hooked.time());
}

TEST(ElasticaFrontend, PefrlCallsHookFourTimesPerStep) {
  RodSystem sys = clamped_arm(6);
  int calls = 0;
  sys.add_interaction(std::make_unique<HookForcing>(
      0, [&](double) { ++calls; }, "count"));
  sys.finalize();
  advance(sys, 5, 1e-4, FrontendStepper::PEFRL);
  EXPECT_EQ(calls, 20);
}

TEST(ElasticaFrontend, AdvanceMatchesRepeatedSteps) {
  RodSystem a = clamped_arm(8), b = clamped_arm(8);
  a.add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.0, 1.0, 0.5)));
  b.add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.0, 1.0, 0.5)));
  a.finalize();
  b.finalize();
  const double t = advance(a, 123, 1e-4, FrontendStepper::PositionVerlet);
  for (int i = 0; i < 123; ++i) b.step(1e-4);
  EXPECT_EQ(t, b.time());
  EXPECT_EQ(a.step_count(), 123);
  EXPECT_EQ((a.rods()[0].position - b.rods()[0].position).cwiseAbs().maxCoeff(), 0.0);
}

TEST(ElasticaFrontend, AdvanceRejectsBadArgumentsAndReportsDivergence) {
  RodSystem sys = clamped_arm(6);
  sys.add_interaction(std::make_unique<EndpointForces>(0, Vec3::Zero(), Vec3(1e305, 0, 0), 1e-4));
  sys.finalize();
  EXPECT_THROW(advance(sys, 10, -1.0, FrontendStepper::PositionVerlet), InvalidArgument);
  EXPECT_THROW(advance(sys, -1, 1e-4, FrontendStepper::PositionVerlet), InvalidArgument);
  EXPECT_THROW(advance(sys, 50, 1e-4, FrontendStepper::PositionVerlet), SimulationDiverged);
}

TEST(ElasticaFrontend, PositionVerletEndTimeEqualsTheSystemTime) {
  // Times of the shape scripts reach (sums of dt) and awkward dt: the prediction is the system's
  // own sequence of additions, so the two agree exactly.
  for (double dt : {1e-4, 3.3e-5, 0.07 * 3.0 / 100.0, 1.0 / 3.0}) {
    RodSystem sys = clamped_arm(4);
    sys.finalize();
    double t = 0.1 * dt;
    sys.set_time(t);
    for (int i = 0; i < 50; ++i) {
      t = time_after_position_verlet_step(t, dt);
      sys.step(dt);
      ASSERT_EQ(t, sys.time()) << "dt " << dt << " step " << i;
    }
    EXPECT_EQ(advance(sys, 37, dt, FrontendStepper::PositionVerlet), [&] {
      for (int i = 0; i < 37; ++i) t = time_after_position_verlet_step(t, dt);
      return t;
    }());
  }
}

TEST(ElasticaFrontend, StepQueueEqualsSingleSteps) {
  RodSystem queued = clamped_arm(9), single = clamped_arm(9), chunked = clamped_arm(9);
  for (RodSystem* s : {&queued, &single, &chunked}) {
    s->add_interaction(std::make_unique<GravityForces>(0, Vec3(0.0, -9.81, 0.0)));
    s->finalize();
  }
  StepQueue q, q_chunked;  // q_chunked runs in pieces (the engine's Ctrl-C checks)
  const double dt = 1e-4;
  double t = 0.25;
  EXPECT_TRUE(q.empty());
  for (int i = 0; i < 25; ++i) {
    ASSERT_TRUE(q.continues(t, dt));
    single.set_time(t);
    advance(single, 1, dt, FrontendStepper::PositionVerlet);  // one `step` call
    q_chunked.push(t, dt);
    t = q.push(t, dt);
    EXPECT_EQ(t, single.time());
  }
  EXPECT_FALSE(q.continues(t + 1e-9, dt));
  EXPECT_FALSE(q.continues(t, 2 * dt));
  EXPECT_EQ(q.size(), 25);
  EXPECT_EQ(q.run(queued), single.time());
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(queued.step_count(), single.step_count());
  const Rod &a = queued.rods()[0], &b = single.rods()[0];
  EXPECT_EQ((a.position - b.position).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((a.velocity - b.velocity).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((a.director - b.director).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((a.internal_forces - b.internal_forces).cwiseAbs().maxCoeff(), 0.0);
  for (long left : {25, 18, 11, 4}) {
    EXPECT_EQ(q_chunked.size(), left);
    q_chunked.run(chunked, 7);
  }
  EXPECT_TRUE(q_chunked.empty());
  EXPECT_EQ(chunked.time(), single.time());
  EXPECT_EQ(chunked.step_count(), single.step_count());
  const Rod& c = chunked.rods()[0];
  EXPECT_EQ((c.position - b.position).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((c.velocity - b.velocity).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((c.director - b.director).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((c.internal_forces - b.internal_forces).cwiseAbs().maxCoeff(), 0.0);
}
