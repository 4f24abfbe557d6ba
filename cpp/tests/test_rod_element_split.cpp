// One rod's step over two threads by element ranges (rod/element_split.hpp) against the same
// step on one thread: states and workspace must be bit-identical (==) for every vector ISA, at
// rod sizes with and without a remainder block and at the smallest split size, with
// PositionVerlet (steps() with its fused drift pairs, step()) and PEFRL, a clamped end, gravity
// folded into the kick, a folded and an unfolded damper, torque forcings, legacy damping, and a
// forcing that reads the state and workspace mid-step; also with two threads stepping rods at
// once (one gets the worker, the other steps alone).
#include <gtest/gtest.h>

#include <limits>
#include <memory>
#include <string>
#include <thread>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/element_split.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/frontend_hooks.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

/// Restores the process-wide split policy when a test ends.
struct SplitGuard {
  ElementSplit mode = element_split();
  int min_elements = element_split_min_elements();
  ~SplitGuard() {
    set_element_split(mode);
    set_element_split_min_elements(min_elements);
  }
};

void expect_same(const RodSystem& a, const RodSystem& b, const std::string& what) {
  ASSERT_EQ(a.time(), b.time()) << what;
  for (int i = 0; i < a.n_rods(); ++i) {
    const Rod &ra = a.rods()[i], &rb = b.rods()[i];
    auto same = [&](const auto& x, const auto& y, const char* name) {
      EXPECT_TRUE(x.size() == y.size() && (x.array() == y.array()).all()) << what << ": " << name;
    };
    same(ra.position, rb.position, "positions");
    same(ra.velocity, rb.velocity, "velocities");
    same(ra.omega, rb.omega, "omega");
    same(ra.director, rb.director, "directors");
    same(ra.lengths, rb.lengths, "lengths");
    same(ra.dilatation, rb.dilatation, "dilatation");
    same(ra.tangents, rb.tangents, "tangents");
    same(ra.sigma, rb.sigma, "sigma");
    same(ra.kappa, rb.kappa, "kappa");
    same(ra.internal_stress, rb.internal_stress, "internal stress");
    same(ra.internal_couple, rb.internal_couple, "internal couple");
    same(ra.dilatation_rate, rb.dilatation_rate, "dilatation rate");
    same(ra.voronoi_dilatation, rb.voronoi_dilatation, "voronoi dilatation");
    same(ra.internal_forces, rb.internal_forces, "internal forces");
    same(ra.internal_torques, rb.internal_torques, "internal torques");
    same(ra.acceleration, rb.acceleration, "accelerations");
    same(ra.alpha, rb.alpha, "alpha");
    same(ra.external_forces, rb.external_forces, "external forces");
    same(ra.external_torques, rb.external_torques, "external torques");
  }
}

RodSpec tilted_rod(int n) {  // off-axis so that every component of g and of the state is active
  return straight_rod_spec(n, Vec3(0.1, -0.2, 0.0), Vec3(0.6, 0.0, 0.8), Vec3(0, 1, 0), 1.0,
                           VecX::Constant(1, 0.02), VecX::Constant(1, 1200.0), 2e5, 2e5 / 1.5,
                           27.0 / 28.0);
}

enum class Scenario { FoldedDamperGravity, UnfoldedDampers, Undamped, Legacy, StateHook };

/// A clamped tilted rod with n elements and the forcings/dampers of `scenario`, finalized, with
/// an initial twist and transverse velocity so that every term of the step is non-zero.
std::unique_ptr<RodSystem> make_system(int n, Scenario scenario, double dt) {
  auto s = std::make_unique<RodSystem>();
  s->add_rod(tilted_rod(n));
  s->add_constraint(0, std::make_unique<OneEndFixedBC>(s->rods()[0]));
  s->add_interaction(std::make_unique<GravityForces>(0, Vec3(0.3, -1.1, -9.81)));
  s->add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.0, 2e-3, 1e-3)));
  auto damper = [&](double c) {
    s->add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                         s->rods()[0], DampingProtocol::DampingConstant, c, 0.0, dt));
  };
  switch (scenario) {
    case Scenario::FoldedDamperGravity: damper(0.3); break;
    case Scenario::UnfoldedDampers:  // two dampers: neither folds into the kick
      damper(0.2);
      damper(0.1);
      break;
    case Scenario::Undamped: break;
    case Scenario::Legacy:
      s->set_legacy_damping(0, VecX::Constant(n, 0.05), VecX::Constant(n, 1e-4));
      break;
    case Scenario::StateHook: {
      // reads positions, velocities, κ and F_int mid-step and pushes the tip accordingly
      RodSystem* sys = s.get();
      s->add_interaction(std::make_unique<HookForcing>(
          0,
          [sys, n](double) {
            Rod& r = sys->rods()[0];
            const int mid = n / 2;
            for (int c = 0; c < 3; ++c)
              r.external_forces(c, n) += -0.5 * r.velocity(c, mid) + 1e-3 * r.kappa(c % 3, mid) +
                                         1e-2 * r.internal_forces(c, mid) -
                                         1e-3 * r.position(c, n);
          },
          "state hook"));
      break;
    }
  }
  for (int k = 0; k < n; ++k) s->rods()[0].omega(2, k) = 0.5 * std::sin(0.1 * k);
  s->rods()[0].velocity.row(1).setConstant(1e-2);
  s->finalize();
  return s;
}

/// For every vector ISA: `run` on a system stepped with the split forced on and on one with
/// it off; the results compared with ==, and the rod must have moved.
template <class Run>
void compare(int n, Scenario scenario, double dt, const std::string& name, Run run) {
  if (vector_isas().empty()) GTEST_SKIP() << "no vector rod ISA here: nothing is split";
  IsaGuard isa_guard;
  SplitGuard split_guard;
  for (RodIsa isa : vector_isas()) {
    set_rod_isa(isa);
    const std::string what = name + " n=" + std::to_string(n) + " (" + rod_isa_name(isa) + ")";
    auto split = make_system(n, scenario, dt), serial = make_system(n, scenario, dt);
    const Mat3X start = split->rods()[0].position;
    set_element_split(ElementSplit::On);
    ASSERT_TRUE(element_split_active(n)) << what;
    run(*split);
    set_element_split(ElementSplit::Off);
    ASSERT_FALSE(element_split_active(n)) << what;
    run(*serial);
    expect_same(*split, *serial, what);
    EXPECT_GT((split->rods()[0].position - start).cwiseAbs().maxCoeff(), 1e-7) << what;
  }
}

constexpr double kDt = 1e-5;
const int kSizes[] = {kElementSplitSmallest, 37, 63, 101, 200, 257};

}  // namespace

TEST(RodElementSplit, PositionVerletStepsEqualSerial) {
  for (Scenario scenario : {Scenario::FoldedDamperGravity, Scenario::UnfoldedDampers, Scenario::Undamped,
                      Scenario::Legacy, Scenario::StateHook})
    for (int n : kSizes)
      compare(n, scenario, kDt, "steps() scenario " + std::to_string(static_cast<int>(scenario)),
              [](RodSystem& s) { s.steps(kDt, 300, 7); });
}

TEST(RodElementSplit, SingleStepsWithWorkspaceEqualSerial) {
  for (Scenario scenario : {Scenario::FoldedDamperGravity, Scenario::Undamped, Scenario::StateHook})
    for (int n : {kElementSplitSmallest, 101, 200})
      compare(n, scenario, kDt, "step() scenario " + std::to_string(static_cast<int>(scenario)),
              [](RodSystem& s) {
                for (int i = 0; i < 100; ++i) s.step(kDt, i % 3 == 0);
                s.step(kDt);
              });
}

TEST(RodElementSplit, PefrlEqualsSerial) {
  for (Scenario scenario : {Scenario::FoldedDamperGravity, Scenario::Undamped, Scenario::StateHook})
    for (int n : kSizes)
      compare(n, scenario, kDt, "PEFRL scenario " + std::to_string(static_cast<int>(scenario)),
              [](RodSystem& s) { s.steps_pefrl(kDt, 150, 5); });
}

TEST(RodElementSplit, LargeRotationsTakeTheScalarBranchAlike) {
  // ω large enough that the drift's rotation angle leaves the small-angle series in some
  // blocks of each range (the per-element scalar Rodrigues update)
  compare(101, Scenario::Undamped, kDt, "large rotations", [](RodSystem& s) {
    for (int k = 0; k < 101; k += 9) s.rods()[0].omega(0, k) = 3000.0;  // |ω| dt/2 > 1e-2
    s.steps(kDt, 3);
  });
}

TEST(RodElementSplit, TwoThreadsSteppingAtOnceEqualSerial) {
  SplitGuard guard;
  const int n = 200;
  auto a = make_system(n, Scenario::FoldedDamperGravity, kDt);
  auto b = make_system(n, Scenario::Undamped, kDt);
  auto ra = make_system(n, Scenario::FoldedDamperGravity, kDt);
  auto rb = make_system(n, Scenario::Undamped, kDt);
  set_element_split(ElementSplit::Off);
  ra->steps(kDt, 400);
  rb->steps(kDt, 400);
  set_element_split(ElementSplit::On);
  std::thread other([&] { b->steps(kDt, 400); });
  a->steps(kDt, 400);
  other.join();
  expect_same(*a, *ra, "thread A");
  expect_same(*b, *rb, "thread B");
}

TEST(RodElementSplit, AutoEqualsSerialWhicheverWayItTakes) {
  // "auto" switches between the split and one thread by timing (probes every 1024 force passes
  // or more): the trajectory must not depend on when it does
  SplitGuard guard;
  set_element_split_min_elements(kElementSplitSmallest);
  auto tuned = make_system(200, Scenario::FoldedDamperGravity, kDt);
  auto serial = make_system(200, Scenario::FoldedDamperGravity, kDt);
  set_element_split(ElementSplit::Auto);
  const bool active = element_split_active(200);
  const unsigned long long jobs_before = element_split_stats().jobs;
  for (int i = 0; i < 6; ++i) tuned->steps(kDt, 500);
  // Auto times the split way too (its first passes, then probes), so split jobs must have run
  if (active) {
    EXPECT_GT(element_split_stats().jobs, jobs_before);
  }
  set_element_split(ElementSplit::Off);
  for (int i = 0; i < 6; ++i) serial->steps(kDt, 500);
  expect_same(*tuned, *serial, "auto");
}

TEST(RodElementSplit, Policy) {
  SplitGuard guard;
  set_element_split(ElementSplit::Auto);
  set_element_split_min_elements(100);
  const bool two = std::thread::hardware_concurrency() >= 2;
  const bool vector = !vector_isas().empty() && rod_kernel_isa(100) != common::Isa::Baseline;
  EXPECT_EQ(element_split_active(100), two && vector);
  EXPECT_FALSE(element_split_active(99));
  {
    ElementSplitSuppressed off;
    EXPECT_FALSE(element_split_active(1000));
  }
  EXPECT_EQ(element_split_active(1000), two && vector);
  set_element_split(ElementSplit::On);
  EXPECT_EQ(element_split_active(kElementSplitSmallest), vector);
  EXPECT_FALSE(element_split_active(kElementSplitSmallest - 1));
  set_element_split(ElementSplit::Off);
  EXPECT_FALSE(element_split_active(1000));
  EXPECT_THROW(set_element_split_min_elements(kElementSplitSmallest - 1), InvalidArgument);
  EXPECT_STREQ(element_split_name(ElementSplit::Auto), "auto");
}
