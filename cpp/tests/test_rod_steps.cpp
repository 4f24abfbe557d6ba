// RodSystem::steps(dt, n): n PositionVerlet steps with the drift that ends one step and the
// drift that starts the next fused for the directors (Rod::begin_drift_pair). It must be
// bit-identical to n calls of step() for every ISA, with constraints that restore directors
// (OneEndFixed, FixedConstraint, GeneralConstraint), with none, with joined rods, and fall back
// to plain steps when a constraint reads directors; divergence must be reported at the same
// step, time and rod.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

void expect_same_state(const RodSystem& a, const RodSystem& b, const std::string& what) {
  ASSERT_EQ(a.n_rods(), b.n_rods());
  EXPECT_EQ(a.time(), b.time()) << what;
  EXPECT_EQ(a.step_count(), b.step_count()) << what;
  for (int i = 0; i < a.n_rods(); ++i) {
    const Rod &ra = a.rods()[i], &rb = b.rods()[i];
    EXPECT_TRUE((ra.position.array() == rb.position.array()).all())
        << what << ": positions of rod " << i;
    EXPECT_TRUE((ra.velocity.array() == rb.velocity.array()).all())
        << what << ": velocities of rod " << i;
    EXPECT_TRUE((ra.omega.array() == rb.omega.array()).all()) << what << ": omega of rod " << i;
    EXPECT_TRUE((ra.director.array() == rb.director.array()).all())
        << what << ": directors of rod " << i;
    EXPECT_TRUE((ra.internal_forces.array() == rb.internal_forces.array()).all())
        << what << ": forces of rod " << i;
  }
}

// n steps by steps() and by step() + check, from the same start, for every ISA.
void check_equivalent(const RodSystem& proto, double dt, long n, const std::string& name) {
  IsaGuard guard;
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    RodSystem a = proto, b = proto;
    for (long i = 0; i < n; ++i) {
      a.step(dt, i + 1 == n);
      a.check_finite_after_step();
    }
    b.steps(dt, n);
    expect_same_state(a, b, name + " (" + rod_isa_name(isa) + ")");
    // and in chunks, as simulate() calls it per sample
    RodSystem c = proto;
    for (long done = 0; done < n; done += 7) c.steps(dt, std::min<long>(7, n - done));
    expect_same_state(a, c, name + " in chunks (" + rod_isa_name(isa) + ")");
  }
}

RodSpec bent_rod(int n) {  // off-axis start so that every lane of the rotation is non-trivial
  return straight_rod_spec(n, Vec3(0.1, -0.2, 0.0), Vec3(0, 0.6, 0.8), Vec3(1, 0, 0), 1.0,
                           VecX::Constant(1, 0.03), VecX::Constant(1, 1200.0), 2e6, 2e6 / 3,
                           27.0 / 28.0);
}

/// A constraint whose new directors depend on their current value (element 5's are scaled),
/// so a fused double rotation would change its result; overwrites_directors_only keeps its
/// default answer, false, which must keep steps() from fusing the drifts.
class ScaleDirectors final : public Constraint {
 public:
  std::unique_ptr<Constraint> clone() const override {
    return std::make_unique<ScaleDirectors>(*this);
  }
  void constrain_values(Rod& r, double) override { r.director_at(5) *= 0.999; }
  void constrain_rates(Rod&, double) override {}
};

}  // namespace

TEST(RodSteps, ClampedArmIsBitIdenticalToSingleSteps) {
  for (int n : {20, 50, 100}) {
    const double dt = n == 100 ? 5e-5 : 1e-4;
    const double u[10] = {0.6, -0.4, 0.9, 0.1, -0.5, 0.4, 0.8, -0.8, 0.2, -0.3};
    check_equivalent(clamped_muscle_arm(n, 40.0, dt, u), dt, 300, "arm n_e = " + std::to_string(n));
  }
}

TEST(RodSteps, GeneralAndFixedConstraintsAreBitIdentical) {
  RodSystem s;
  s.add_rod(bent_rod(41));
  s.add_rod(bent_rod(37));
  // rod 0: FixedConstraint-like at node 0 / element 0 and element 17 (directors restored)
  s.add_constraint(
      0, std::make_unique<GeneralConstraint>(
             s.rods()[0], std::vector<int>{0, 18}, std::vector<int>{0, 17},
             std::array<bool, 3>{true, true, true}, std::array<bool, 3>{true, true, true}, true));
  // rod 1: partial masks, directors not restored; plus a clamp of its last element
  s.add_constraint(
      1, std::make_unique<GeneralConstraint>(s.rods()[1], std::vector<int>{3}, std::vector<int>{8},
                                             std::array<bool, 3>{true, false, true},
                                             std::array<bool, 3>{false, true, false}, false));
  // directors restored while ω keeps two components: the element's fused double rotation is
  // overwritten by the constraint, as its single rotations are
  s.add_constraint(
      1, std::make_unique<GeneralConstraint>(s.rods()[1], std::vector<int>{}, std::vector<int>{20},
                                             std::array<bool, 3>{false, false, false},
                                             std::array<bool, 3>{true, false, false}, true));
  s.add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.02, -0.01, 0.005)));
  s.add_interaction(std::make_unique<UniformTorques>(1, Vec3(-0.01, 0.02, 0.0)));
  s.add_interaction(std::make_unique<GravityForces>(1, Vec3(0, 0, -9.81)));
  s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                      s.rods()[0], DampingProtocol::DampingConstant, 2.0, 0.0, 5e-5));
  s.finalize();
  check_equivalent(s, 5e-5, 250, "general constraints");
}

TEST(RodSteps, FreeAndJoinedRodsAreBitIdentical) {
  RodSystem f;
  f.add_rod(bent_rod(64));
  f.add_interaction(std::make_unique<EndpointForces>(0, Vec3(0, 0, 0), Vec3(0.5, -0.2, 0.1), 0.01));
  f.finalize();
  check_equivalent(f, 5e-5, 200, "free rod");

  RodSystem j;
  j.add_rod(arm_rod_spec(40));
  j.add_rod(straight_rod_spec(36, Vec3(0, 0, 1), Vec3(1, 0, 0), Vec3(0, 1, 0), 0.5,
                              VecX::Constant(1, 0.02), VecX::Constant(1, 1000.0), 1e7, 1e7 / 3,
                              27.0 / 28.0));
  auto a = resolve_joint_end(j.rods(), 0, -1, "a"), b = resolve_joint_end(j.rods(), 1, 0, "b");
  j.add_interaction(std::make_unique<FreeJoint>(a, b, 1e3, 0.1));
  j.add_interaction(std::make_unique<UniformForces>(1, Vec3(0, 3, 1)));
  j.add_constraint(0, std::make_unique<OneEndFixedBC>(j.rods()[0]));
  j.finalize();
  check_equivalent(j, 2e-5, 200, "joined rods");
}

TEST(RodSteps, ConstraintReadingDirectorsFallsBackToPlainSteps) {
  RodSystem s;
  s.add_rod(bent_rod(48));
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  s.add_constraint(0, std::make_unique<ScaleDirectors>());
  s.add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.02, -0.01, 0.005)));
  s.finalize();
  check_equivalent(s, 5e-5, 150, "constraint reading directors");
}

TEST(RodSteps, DivergenceIsReportedAtTheSameStep) {
  IsaGuard guard;
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    const double u[10] = {0.6, -0.4, 0.9, 0.1, -0.5, 0.4, 0.8, -0.8, 0.2, -0.3};
    RodSystem proto = clamped_muscle_arm(60, 40.0, 1e-4, u);
    proto.steps(1e-4, 20);
    proto.rods()[0].omega(1, 33) = std::numeric_limits<double>::infinity();
    long step_a = -1, step_b = -2;
    int rod_a = -1, rod_b = -2;
    double t_a = -1, t_b = -2;
    RodSystem a = proto, b = proto;
    try {
      for (int i = 0; i < 50; ++i) {
        a.step(1e-4, false);
        a.check_finite_after_step();
      }
    } catch (const SimulationDiverged& e) {
      step_a = e.step();
      rod_a = e.rod();
      t_a = e.time();
    }
    try {
      b.steps(1e-4, 50);
    } catch (const SimulationDiverged& e) {
      step_b = e.step();
      rod_b = e.rod();
      t_b = e.time();
    }
    EXPECT_EQ(step_a, 21) << rod_isa_name(isa);
    EXPECT_EQ(step_b, step_a) << rod_isa_name(isa);
    EXPECT_EQ(rod_b, rod_a);
    EXPECT_EQ(t_b, t_a);
    // the positions and rates at the report are the failing step's (NaN where it is NaN)
    auto same = [](const auto& x, const auto& y) {
      return ((x.array() == y.array()) || (x.array() != x.array() && y.array() != y.array())).all();
    };
    EXPECT_TRUE(same(a.rods()[0].position, b.rods()[0].position)) << rod_isa_name(isa);
    EXPECT_TRUE(same(a.rods()[0].velocity, b.rods()[0].velocity)) << rod_isa_name(isa);
    EXPECT_TRUE(same(a.rods()[0].omega, b.rods()[0].omega)) << rod_isa_name(isa);
  }
}
