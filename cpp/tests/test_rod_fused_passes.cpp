// RodSystem's merged passes (set_fused_passes): a rod's lone GravityForces formed inside its
// kick instead of through F_ext, and a lone undamped rod's F_int/τ_int stencils formed by the
// kick instead of a pass of their own. Both must be bit-identical (==) to the plain stage
// sequence for every ISA, over long runs, with a clamped end, a damper and a torque forcing
// between the internal forces and the kick; and must not engage where they would change a
// result (a second force writer, PEFRL), also once F_ext is exposed to writes.
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

void expect_same_state(const RodSystem& a, const RodSystem& b, const std::string& what) {
  EXPECT_EQ(a.time(), b.time()) << what;
  for (int i = 0; i < a.n_rods(); ++i) {
    const Rod &ra = a.rods()[i], &rb = b.rods()[i];
    EXPECT_TRUE((ra.position.array() == rb.position.array()).all()) << what << ": positions";
    EXPECT_TRUE((ra.velocity.array() == rb.velocity.array()).all()) << what << ": velocities";
    EXPECT_TRUE((ra.omega.array() == rb.omega.array()).all()) << what << ": omega";
    EXPECT_TRUE((ra.director.array() == rb.director.array()).all()) << what << ": directors";
    EXPECT_TRUE((ra.internal_forces.array() == rb.internal_forces.array()).all())
        << what << ": internal forces";
    EXPECT_TRUE((ra.internal_torques.array() == rb.internal_torques.array()).all())
        << what << ": internal torques";
    EXPECT_TRUE((ra.acceleration.array() == rb.acceleration.array()).all())
        << what << ": accelerations";
    EXPECT_TRUE((ra.external_forces.array() == rb.external_forces.array()).all())
        << what << ": external forces";
  }
}

/// For every ISA: `run` on a copy of `proto` with the merged passes and on one without, and
/// the two states compared with ==.
template <class Run>
void compare_runs(const RodSystem& proto, const std::string& name, Run run) {
  IsaGuard guard;
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    RodSystem fused = proto, plain = proto;
    ASSERT_TRUE(fused.fused_passes());
    plain.set_fused_passes(false);
    run(fused);
    run(plain);
    expect_same_state(fused, plain, name + " (" + rod_isa_name(isa) + ")");
  }
}

/// n steps of `proto` with the merged passes and without, by steps() (lean steps, the drift
/// pairs) and by step() (every step publishes the workspace); the rod must also have moved
/// away from its start (the comparison is not of a resting rod).
void check_fused_equals_plain(const RodSystem& proto, double dt, long n, const std::string& name) {
  compare_runs(proto, name + ", steps()", [&](RodSystem& s) {
    s.steps(dt, n);
    EXPECT_GT((s.rods()[0].position - proto.rods()[0].position).cwiseAbs().maxCoeff(), 1e-6);
  });
  compare_runs(proto, name + ", step()", [&](RodSystem& s) {
    for (long i = 0; i < n / 10; ++i) s.step(dt);
  });
}

RodSpec tilted_rod(int n) {  // off-axis so that every component of g and of the state is active
  return straight_rod_spec(n, Vec3(0.1, -0.2, 0.0), Vec3(0.6, 0.0, 0.8), Vec3(0, 1, 0), 1.0,
                           VecX::Constant(1, 0.02), VecX::Constant(1, 1200.0), 2e5, 2e5 / 1.5,
                           27.0 / 28.0);
}

RodSystem clamped(int n, bool damper, bool torque_forcing, double dt) {
  RodSystem s;
  s.add_rod(tilted_rod(n));
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0.3, -1.1, -9.81)));
  if (torque_forcing) s.add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.0, 2e-3, 1e-3)));
  if (damper)
    s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                        s.rods()[0], DampingProtocol::DampingConstant, 0.3, 0.0, dt));
  s.finalize();
  return s;
}

}  // namespace

TEST(RodFusedPasses, GravityDamperClampAndTorqueForcing) {
  const double dt = 1e-5;
  for (int n : {37, 200}) {  // a remainder block, and a long rod
    const RodSystem s = clamped(n, true, true, dt);
    EXPECT_TRUE(s.kick_forms_gravity(0));
    check_fused_equals_plain(s, dt, 1200, "damped n=" + std::to_string(n));
  }
}

TEST(RodFusedPasses, UndampedDeferredStencils) {
  const double dt = 1e-5;
  for (int n : {2, 3, 37, 200}) {  // fewer elements than a vector: boundary and scalar branches
    check_fused_equals_plain(clamped(n, false, true, dt), dt, 1200,
                             "undamped n=" + std::to_string(n));
    // without gravity: only the deferred stencils (the dynamic cantilever's case)
    RodSystem s;
    s.add_rod(tilted_rod(n));
    s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
    s.rods()[0].velocity.row(1).setConstant(1e-2);
    s.finalize();
    EXPECT_FALSE(s.kick_forms_gravity(0));
    check_fused_equals_plain(s, dt, 1200, "no forcing n=" + std::to_string(n));
  }
}

TEST(RodFusedPasses, GravityNotFoldedNextToAnotherForceWriter) {
  const double dt = 1e-5;
  RodSystem s;
  s.add_rod(tilted_rod(40));
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0.0, 0.0, -9.81)));
  s.add_interaction(std::make_unique<EndpointForces>(0, Vec3::Zero(), Vec3(1e-3, 0.0, 0.0), 1e-3));
  s.finalize();
  EXPECT_FALSE(s.kick_forms_gravity(0));  // F_ext = (0 + m g) + f: the order of two writers
  check_fused_equals_plain(s, dt, 1000, "gravity + endpoint force");
}

TEST(RodFusedPasses, PefrlKeepsGravityInExternalForces) {
  // PEFRL's stages accumulate F_ext over a step (PyElastica zeroes it once per step), which a
  // kick-formed m·g would not reproduce: the fold must stay off there.
  const double dt = 1e-5;
  compare_runs(clamped(40, true, false, dt), "PEFRL",
               [&](RodSystem& s) { s.steps_pefrl(dt, 300); });
  // the undamped deferred kick without consuming F_ext (PEFRL's stages)
  compare_runs(clamped(40, false, false, dt), "PEFRL undamped",
               [&](RodSystem& s) { s.steps_pefrl(dt, 300); });
}

TEST(RodFusedPasses, ExposedExternalForcesAddToTheFoldedGravity) {
  // Once F_ext is handed out (a front end's view) the kick reads it again: a force written into
  // it between steps acts on the next kick, with m·g added to it, as in the plain sequence.
  const double dt = 1e-5;
  const RodSystem proto = clamped(40, true, false, dt);
  EXPECT_TRUE(proto.kick_forms_gravity(0));
  compare_runs(proto, "exposed F_ext", [&](RodSystem& s) {
    s.steps(dt, 200);
    s.rods()[0].expose_external_forces();
    const double v_before = s.rods()[0].velocity(0, 40);
    s.rods()[0].external_forces(0, 40) = 1.0;
    s.step(dt);
    // the written 1 N on the end node (~0.019 kg) adds ~5e-4 m/s in one step; m·g alone 3e-6
    EXPECT_GT(s.rods()[0].velocity(0, 40) - v_before, 2e-4);
    s.steps(dt, 200);
  });
}
