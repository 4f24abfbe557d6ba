// GoogleTest for the rod contacts (rod/contact_*.hpp): geometry against brute force, the
// physical invariants each contact must keep, and argument validation. Agreement with
// PyElastica is tested in tests/elastica/test_contact_*.py.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/contact_geometry.hpp"
#include "softkoop/rod/contact_plane.hpp"
#include "softkoop/rod/contact_rigid_body.hpp"
#include "softkoop/rod/contact_rod.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/system.hpp"

using namespace softkoop;
using namespace softkoop::rod;

namespace {

RodSpec horizontal_rod(int n, const Vec3& start, const Vec3& dir, double radius = 0.01) {
  return straight_rod_spec(n, start, dir, Vec3(0, 0, 1), 0.3, VecX::Constant(1, radius),
                           VecX::Constant(1, 1000.0), 1e5, 1e5 / 3, 27.0 / 28.0);
}

Vec3 total_force(const Rod& r) { return r.external_forces.rowwise().sum(); }

}  // namespace

TEST(ContactGeometry, SegmentDistanceIsTheSampledMinimum) {
  std::srand(3);
  auto rnd = [] { return 2.0 * std::rand() / RAND_MAX - 1.0; };
  for (int trial = 0; trial < 200; ++trial) {
    const Vec3 x1(rnd(), rnd(), rnd()), e1(rnd(), rnd(), rnd());
    const Vec3 x2(rnd(), rnd(), rnd()), e2(rnd(), rnd(), rnd());
    const Vec3 d = contact::segment_distance(x1, e1, x2, e2);
    double best = std::numeric_limits<double>::infinity();
    const int m = 400;
    for (int a = 0; a <= m; ++a)
      for (int b = 0; b <= m; ++b)
        best = std::min(best, (x2 + (b / double(m)) * e2 - x1 - (a / double(m)) * e1).norm());
    // The returned vector joins two points of the segments and is (nearly) the shortest one.
    EXPECT_LE(d.norm(), best + 1e-12) << trial;
    EXPECT_GE(d.norm(), best - 5e-3) << trial;
  }
}

TEST(RodRodContact, ConservesMomentumAndPushesApart) {
  RodSystem s;
  s.add_rod(horizontal_rod(10, Vec3(-0.15, 0, 0), Vec3(1, 0, 0)));
  s.add_rod(horizontal_rod(8, Vec3(0.01, -0.15, 0.015), Vec3(0, 1, 0), 0.008));  // overlapping
  s.add_interaction(std::make_unique<RodRodContact>(0, 1, 1e3, 0.5));
  s.finalize();
  std::vector<Rod>& rods = s.rods();
  for (Rod& r : rods) r.compute_internal_forces_and_torques();
  s.interactions()[0]->apply(rods, 0.0);
  const Vec3 f0 = total_force(rods[0]), f1 = total_force(rods[1]);
  EXPECT_GT(f0.norm(), 1.0);                       // it touched
  EXPECT_LT((f0 + f1).norm(), 1e-12 * f0.norm());  // action = reaction
  EXPECT_LT(f0[2], 0.0);                           // the lower rod is pushed down
  EXPECT_GT(f1[2], 0.0);                           // the upper one up
}

TEST(RodPlaneContact, HoldsARestingRodAndIgnoresADistantOne) {
  for (double height : {0.01, 0.5}) {  // resting on the plane (radius 0.01) / far above it
    RodSystem s;
    s.add_rod(horizontal_rod(10, Vec3(0, 0, height), Vec3(1, 0, 0)));
    s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0, 0, -9.81)));
    s.add_interaction(
        std::make_unique<RodPlaneContact>(0, 10, Plane{Vec3::Zero(), Vec3(0, 0, 1)}, 100.0, 0.1));
    s.finalize();
    for (int i = 0; i < 2000; ++i) s.step(1e-4);
    const double z = s.rods()[0].position.row(2).mean();
    if (height < 0.02)
      EXPECT_NEAR(z, height, 1e-6);  // the plane cancels gravity: it neither sinks nor lifts
    else
      EXPECT_NEAR(z, height - 0.5 * 9.81 * 0.2 * 0.2, 1e-6);  // free fall
  }
}

TEST(RodPlaneContact, FrictionOpposesSliding) {
  RodSystem s;
  s.add_rod(horizontal_rod(10, Vec3(0, 0, 0.01), Vec3(1, 0, 0)));
  s.rods()[0].velocity.row(0).setConstant(0.5);  // sliding forward along its axis
  s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0, 0, -9.81)));
  AnisotropicFriction mu{1e-4, Vec3(0.4, 0.4, 0.4), Vec3(0.2, 0.3, 0.4)};
  s.add_interaction(
      std::make_unique<RodPlaneContact>(0, 10, Plane{Vec3::Zero(), Vec3(0, 0, 1)}, 100.0, 0.1, mu));
  s.finalize();
  for (int i = 0; i < 1000; ++i) s.step(1e-4);
  // Forward kinetic friction μ_f g decelerates the rod: v = 0.5 − 0.2·9.81·t.
  EXPECT_NEAR(s.rods()[0].velocity.row(0).mean(), 0.5 - 0.2 * 9.81 * 0.1, 2e-3);
}

TEST(RodRigidBodyContact, PushesTheRodOutOfTheCylinder) {
  RodSystem s;
  s.add_rod(horizontal_rod(10, Vec3(-0.15, 0, 0.035), Vec3(1, 0, 0)));  // 5 mm into it
  StaticBody c;
  c.radius = 0.03;
  c.length = 0.2;
  c.directors << 0, 0, 1, 1, 0, 0, 0, 1, 0;  // d1 = z, d2 = x, d3 = y
  s.add_interaction(std::make_unique<RodRigidBodyContact>(0, c, 1e3, 0.0, 0.0, 0.0));
  s.finalize();
  std::vector<Rod>& rods = s.rods();
  rods[0].compute_internal_forces_and_torques();
  s.interactions()[0]->apply(rods, 0.0);
  const Vec3 f = total_force(rods[0]);
  EXPECT_GT(f[2], 0.0);
  EXPECT_LT(std::abs(f[0]) + std::abs(f[1]), 1e-9 * f[2]);
}

TEST(RodRigidBodyContact, PointDistanceIsTheSampledMinimum) {
  const Vec3 x1(0.1, -0.2, 0.3), e1(0.5, 0.4, -0.1), x2(0.3, 0.2, 0.1);
  double best = std::numeric_limits<double>::infinity();
  for (int a = 0; a <= 10000; ++a) best = std::min(best, (x2 - x1 - (a / 1e4) * e1).norm());
  EXPECT_NEAR(contact::point_distance(x1, e1, x2).norm(), best, 1e-8);
}

TEST(Contact, RejectsBadArguments) {
  const Plane p{Vec3::Zero(), Vec3(0, 0, 1)};
  EXPECT_THROW(RodPlaneContact(0, 4, p, -1.0, 0.0), InvalidArgument);
  EXPECT_THROW(RodPlaneContact(0, 4, Plane{Vec3::Zero(), Vec3(0, 0, 2)}, 1.0, 0.0),
               InvalidArgument);
  EXPECT_THROW(RodPlaneContact(0, 4, p, 1.0, 0.0, AnisotropicFriction{0.0, {}, {}}),
               InvalidArgument);
  EXPECT_THROW(RodRodContact(0, 0, 1.0, 0.0), InvalidArgument);
  EXPECT_THROW(RodSelfContact(0, 1.0, std::nan("")), InvalidArgument);
}

TEST(RodPlaneContact, RejectsARodOfAnotherSize) {
  RodSystem s;
  s.add_rod(horizontal_rod(10, Vec3(0, 0, 0.01), Vec3(1, 0, 0)));
  s.add_interaction(
      std::make_unique<RodPlaneContact>(0, 8, Plane{Vec3::Zero(), Vec3(0, 0, 1)}, 1.0, 0.0));
  s.finalize();
  EXPECT_THROW(s.step(1e-4), InvalidArgument);
}

TEST(RodPlaneContact, WidePassesEqualTheBaselineBitForBit) {
  // The AVX2 passes (four elements per instruction, then pairs, then a lone element) against
  // the baseline ones, on a rod crawling on the plane (gravity, a muscle wave, anisotropic
  // friction with a slip tolerance that puts elements on both the static and the kinetic
  // branch), for element counts that end in every kind of partial block.
  if (!rod_isa_supported(RodIsa::Avx2)) GTEST_SKIP() << "no AVX2 on this CPU";
  const RodIsa before = rod_isa();
  for (int n : {5, 6, 7, 13, 50}) {
    auto run = [&](RodIsa isa) {
      set_rod_isa(isa);
      RodSystem s;
      s.add_rod(horizontal_rod(n, Vec3(0, 0, 0.0099), Vec3(1, 0, 0)));
      Rod& r = s.rods()[0];
      r.velocity.row(1).setConstant(0.02);
      s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0, 0, -9.81)));
      VecX beta = VecX::LinSpaced(n, 1e-3, 3e-3), arc = VecX::LinSpaced(n, 0.0, 0.3);
      s.add_interaction(std::make_unique<MuscleTorques>(0, beta, arc, 0.5, 2 * M_PI / 0.3, 0.0,
                                                        Vec3(0, 0, 1), 0.01));
      AnisotropicFriction mu{1e-3, Vec3(0.8, 1.2, 1.6), Vec3(0.4, 0.6, 0.8)};
      s.add_interaction(std::make_unique<RodPlaneContact>(0, n, Plane{Vec3::Zero(), Vec3(0, 0, 1)},
                                                          10.0, 1e-3, mu));
      s.finalize();
      for (int i = 0; i < 800; ++i) s.step(1e-4);
      return s;
    };
    const RodSystem base = run(RodIsa::Scalar), wide = run(RodIsa::Avx2);
    const Rod &a = base.rods()[0], &b = wide.rods()[0];
    EXPECT_GT((a.velocity).cwiseAbs().maxCoeff(), 1e-4) << n;  // the rod moves
    EXPECT_EQ((a.position - b.position).cwiseAbs().maxCoeff(), 0.0) << n;
    EXPECT_EQ((a.velocity - b.velocity).cwiseAbs().maxCoeff(), 0.0) << n;
    EXPECT_EQ((a.omega - b.omega).cwiseAbs().maxCoeff(), 0.0) << n;
    EXPECT_EQ((a.director - b.director).cwiseAbs().maxCoeff(), 0.0) << n;
  }
  set_rod_isa(before);
}
