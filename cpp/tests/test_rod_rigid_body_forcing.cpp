// GoogleTest for the rod forcings acting on a free rigid body (rod/rigid_body_forcing.hpp): the
// loads PyElastica's classes add to a body's one node, and argument validation. Agreement with
// PyElastica in a run is tested in tests/elastica/test_rigid_body_free.py.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/rigid_body.hpp"
#include "softkoop/rod/rigid_body_forcing.hpp"

using namespace softkoop;
using namespace softkoop::rod;

// The rod forcings on a body, applied once by hand: the loads PyElastica's classes add.
TEST(RigidBodyForcing, RodForcingsActOnTheOneNode) {
  std::vector<Rod> rods;
  std::vector<RigidBody> bodies(1);  // the forcings read only the directors
  RigidBody& b = bodies[0];
  b.directors << 0, 1, 0, 0, 0, 1, 1, 0, 0;  // rows d1, d2, d3 = y, z, x
  const Vec3 start(1, 2, 3), end(-4, 0.5, 1);
  RigidBodyForcing::endpoint_forces(0, start, end, 2.0).apply_with_bodies(rods, bodies, 0.5);
  EXPECT_LT((b.external_forces - 0.25 * (start + end)).norm(), 1e-15);  // ramp factor t / T
  b.zero_external();
  RigidBodyForcing::endpoint_forces(0, start, end, 2.0).apply_with_bodies(rods, bodies, 5.0);
  EXPECT_LT((b.external_forces - (start + end)).norm(), 1e-15);  // full force after the ramp
  b.zero_external();
  RigidBodyForcing::uniform_forces(0, Vec3(3, -1, 7)).apply_with_bodies(rods, bodies, 0.0);
  EXPECT_EQ(b.external_forces, Vec3::Zero());  // the end-node halves cancel it exactly here
  RigidBodyForcing::uniform_torques(0, Vec3(1, 2, 3)).apply_with_bodies(rods, bodies, 0.0);
  EXPECT_EQ(b.external_torques, Vec3(2, 3, 1));  // Q τ: the lab torque in the body frame
  b.zero_external();
  const Vec3 n(0, 1, 0), r(1, 0, 0);
  auto sinusoidal = RigidBodyForcing::endpoint_forces_sinusoidal(0, 2.0, 1.0, 1.0, n, r);
  sinusoidal.apply_with_bodies(rods, bodies, 0.5);  // ramp: −2 (f_s + f_e) n
  EXPECT_LT((b.external_forces - Vec3(0, -6, 0)).norm(), 1e-15);
  b.zero_external();
  sinusoidal.apply_with_bodies(rods, bodies, 2.0);  // phase π/2: (f_s + f_e) n
  EXPECT_LT((b.external_forces - Vec3(0, 3, 0)).norm(), 1e-14);
  EXPECT_THROW(RigidBodyForcing::endpoint_forces(0, start, end, 0.0), InvalidArgument);
  EXPECT_THROW(RigidBodyForcing::uniform_torques(-1, start), InvalidArgument);
  EXPECT_THROW(sinusoidal.apply(rods, 0.0), InvalidArgument);
}

TEST(RigidBodyForcing, SinusoidalArgumentsAreNamed) {
  const Vec3 n(0, 1, 0), bad(std::nan(""), 0, 0);
  try {
    RigidBodyForcing::endpoint_forces_sinusoidal(0, 1.0, 1.0, 1.0, n, bad);
    FAIL() << "a non-finite roll direction was accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("normal/roll"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RigidBodyForcing::endpoint_forces_sinusoidal(0, 1.0, 1.0, -1.0, n, n),
               InvalidArgument);
}
