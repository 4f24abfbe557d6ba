// GoogleTest for free rigid bodies (rod/rigid_body.hpp) in a RodSystem: the stepper's exactness
// for a constant force, torque-free rotation invariants, the reaction of rod contact (momentum),
// divergence detection and validation (the rod forcings on a body are in
// test_rod_rigid_body_forcing.cpp). Agreement with PyElastica is tested in
// tests/elastica/test_rigid_body_free.py.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/contact_rigid_body.hpp"
#include "softkoop/rod/rigid_body.hpp"
#include "softkoop/rod/rigid_body_gravity.hpp"
#include "softkoop/rod/system.hpp"

using namespace softkoop;
using namespace softkoop::rod;

namespace {

RodSpec far_rod(const Vec3& start, const Vec3& dir) {
  return straight_rod_spec(8, start, dir, Vec3(0, 0, 1), 0.3, VecX::Constant(1, 0.01),
                           VecX::Constant(1, 1000.0), 1e5, 1e5 / 3, 27.0 / 28.0);
}

RigidBody cylinder(double radius, double length, double density) {
  RigidBody b;
  b.shape = RigidBody::Shape::Cylinder;
  b.radius = radius;
  b.length = length;
  b.mass = M_PI * radius * radius * length * density;
  const double side = b.mass * (3 * radius * radius + length * length) / 12.0;
  const Vec3 j(side, side, 0.5 * b.mass * radius * radius);
  b.inertia = j.asDiagonal();
  b.inv_inertia = j.cwiseInverse().asDiagonal();
  return b;
}

Vec3 momentum(const RodSystem& s) {
  Vec3 p = Vec3::Zero();
  const Rod& r = s.rods()[0];
  for (int k = 0; k < r.n_nodes(); ++k) p += r.mass[k] * r.velocity.col(k);
  return p + s.bodies()[0].mass * s.bodies()[0].velocity;
}

}  // namespace

// PositionVerlet is exact for a constant force. (PEFRL is not compared: PyElastica zeroes the
// loads once per step, so a forcing's contributions accumulate over its four stages.)
TEST(RigidBody, FallsExactlyUnderGravity) {
  {
    const bool pefrl = false;
    RodSystem s;
    s.add_rod(far_rod(Vec3(5, 0, 0), Vec3(1, 0, 0)));
    RigidBody b = cylinder(0.02, 0.1, 1000.0);
    b.velocity = Vec3(0.5, 0.0, 1.0);
    s.add_body(b);
    const Vec3 g(0, 0, -9.81);
    s.add_interaction(std::make_unique<RigidBodyGravity>(0, g));
    s.finalize();
    const double dt = 1e-3;
    const int n = 500;
    if (pefrl)
      s.steps_pefrl(dt, n);
    else
      s.steps(dt, n);
    const double t = n * dt;
    const Vec3 exact = b.velocity * t + 0.5 * g * t * t;
    EXPECT_LT((s.bodies()[0].position - exact).norm(), 1e-12) << "pefrl " << pefrl;
    EXPECT_LT((s.bodies()[0].velocity - (b.velocity + g * t)).norm(), 1e-12);
  }
}

TEST(RigidBody, TorqueFreeRotationKeepsOrthonormalDirectors) {
  RodSystem s;
  s.add_rod(far_rod(Vec3(5, 0, 0), Vec3(1, 0, 0)));
  RigidBody b = cylinder(0.03, 0.2, 1000.0);
  b.omega = Vec3(3.0, -1.0, 20.0);
  s.add_body(b);
  s.finalize();
  auto energy = [](const RigidBody& x) { return 0.5 * x.omega.dot(x.inertia * x.omega); };
  s.steps_pefrl(1e-4, 2000);
  const RigidBody& e = s.bodies()[0];
  // The kick updates ω explicitly (PyElastica's scheme), so the energy drifts at first order.
  EXPECT_NEAR(energy(e), energy(b), 1e-2 * energy(b));
  EXPECT_LT((e.directors * e.directors.transpose() - Mat3R::Identity()).norm(), 1e-12);
  EXPECT_GT(std::abs(e.omega[0] - 3.0), 0.1);  // (J ω) × ω turned ω about the axis
}

TEST(RigidBody, RodContactConservesMomentum) {
  RodSystem s;
  s.add_rod(far_rod(Vec3(-0.15, 0.05, 0.035), Vec3(1, 0, 0)));
  for (int k = 0; k < s.rods()[0].n_nodes(); ++k) s.rods()[0].velocity(2, k) = -0.5;
  RigidBody b = cylinder(0.03, 0.2, 1000.0);
  b.position = Vec3(0.03, 0, 0);
  b.directors << 0, 0, 1, 1, 0, 0, 0, 1, 0;  // axis d3 along y
  s.add_body(b);
  StaticBody shape;
  shape.radius = b.radius;
  shape.length = b.length;
  s.add_interaction(std::make_unique<RodRigidBodyContact>(0, shape, 5e3, 2.0, 0.0, 0.0, 0));
  s.finalize();
  const Vec3 p0 = momentum(s);
  s.steps(1e-4, 1000);
  EXPECT_LT((momentum(s) - p0).norm(), 1e-12 * p0.norm());
  EXPECT_LT(s.bodies()[0].velocity[2], -1e-3);  // pushed down by the rod
  EXPECT_GT(s.bodies()[0].omega.norm(), 1e-6);  // off-centre hit: it turns
}

TEST(RigidBody, NonFiniteStateIsDetected) {
  RodSystem s;
  s.add_rod(far_rod(Vec3(5, 0, 0), Vec3(1, 0, 0)));
  s.add_body(cylinder(0.02, 0.1, 1000.0), "the cylinder");
  s.finalize();
  s.bodies()[0].velocity[0] = std::numeric_limits<double>::quiet_NaN();
  try {
    s.steps(1e-4, 3);
    FAIL() << "no SimulationDiverged";
  } catch (const SimulationDiverged& e) {
    EXPECT_NE(std::string(e.what()).find("the cylinder"), std::string::npos);
  }
}

TEST(RigidBody, InvalidBodyIsRejected) {
  RodSystem s;
  RigidBody b = cylinder(0.02, 0.1, 1000.0);
  b.mass = 0.0;
  EXPECT_THROW(s.add_body(b), InvalidArgument);
}
