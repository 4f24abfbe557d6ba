// GoogleTest for the rod contacts (rod/contact_*.hpp): geometry against brute force, the
// physical invariants each contact must keep, and argument validation. Agreement with
// PyElastica is tested in tests/elastica/test_contact_*.py.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/contact_geometry.hpp"
#include "softkoop/rod/contact_plane.hpp"
#include "softkoop/rod/contact_rigid_body.hpp"
#include "softkoop/rod/contact_rod.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/system.hpp"

// The per-element formulas themselves (internal linkage: this unit compiles its own copy).
#include "../src/rod/contact_plane_kernels.hpp"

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

namespace {
std::uint64_t bits_of(double x) {
  std::uint64_t b;
  std::memcpy(&b, &x, sizeof b);
  return b;
}
}  // namespace

TEST(RodPlaneContact, SlipShortcutGivesTheFullFormulasBits) {
  // Far beyond twice the slip tolerance the slip function skips its square root and division;
  // around that bound, on both sides and within rounding of it, it must give the bits of the
  // full formula (which an infinite bound always takes).
  for (double tol : {1e-8, 1e-3, 0.7}) {
    const double far = slip_far_bound(tol);
    const Vec3 dirs[] = {Vec3(0.6, 0.0, 0.8), Vec3(1.0, 2.0, 2.0) / 3.0, Vec3(0.0, -1.0, 0.0)};
    std::vector<double> speeds;  // |v| / tol
    for (double d : {0.0, 1e-12, 1e-9, 1e-7, 4e-7, 5e-7, 1e-6, 1e-3, 0.3})
      for (double sgn : {-1.0, 1.0}) speeds.push_back(2.0 * (1.0 + sgn * d));
    for (double q : {0.5, 1.0, 1.5, 3.0, 1e3}) speeds.push_back(q);
    for (double ulps = -4; ulps <= 4; ++ulps)  // |v|² within a few roundings of the bound
      speeds.push_back(std::sqrt(far) / tol * (1.0 + ulps * 1e-16));
    for (const Vec3& d : dirs)
      for (double q : speeds) {
        const double s = q * tol;
        const Vec3T<double> v{{s * d[0], s * d[1], s * d[2]}};
        EXPECT_EQ(bits_of(slip_function<double>(v, tol, far)),
                  bits_of(slip_function<double>(v, tol, HUGE_VAL)))
            << "tol " << tol << " |v|/tol " << q;
      }
  }
}

TEST(RodPlaneContact, SlippingRollingShortcutGivesTheFullFormulasBits) {
  // A slipping element's static rolling friction takes only the sign of the no-slip force;
  // against the full formula, written out here, on both signs, near underflow and at the
  // radius bounds (one element, Q = identity, axial = x, rolling = z: ta = τ_x, fr = f_z).
  double Q[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, axial[3] = {1, 0, 0}, rolling[3] = {0, 0, 1};
  double nh[3] = {0, 0, 1}, origin[3] = {0, 0, 0};
  for (double slip : {0.0, 0.3})
    for (double rk : {1e-12, 1e-10, 0.02, 1e10})
      for (double fz : {-2.0, -1e-300, 0.0, 1e-300, 3.0})
        for (double tx : {-1.5, 0.0, 1e-295, 0.25}) {
          double T_int[3] = {tx, 0.0, 0.0}, T_ext[3] = {0.0, 0.0, 0.0};
          double f_elem[3] = {0.0, 0.0, fz}, radius = rk, N = 2.0, slip_rolling = slip;
          double f_rolling[3];
          char contact = 1;
          PlaneContactArrays a{};
          a.ne = 1, a.nh = nh, a.origin = origin, a.ss = 0.7;
          a.Q = Q, a.T_int = T_int, a.T_ext = T_ext, a.axial = axial, a.rolling = rolling;
          a.f_elem = f_elem, a.radius = &radius, a.N = &N, a.slip_rolling = &slip_rolling;
          a.contact = &contact, a.f_rolling = f_rolling;
          static_rolling_friction<double>(a, 0);
          const double ta = tx, noslip = -((rk * fz - 2.0 * ta) / 3.0 / rk);
          const double fmax = slip * a.ss * N;
          const double mag = lanes::min(std::fabs(noslip), fmax) * lanes::sign(noslip);
          EXPECT_EQ(bits_of(f_rolling[2]), bits_of(mag * 1.0))
              << "slip " << slip << " r " << rk << " f_z " << fz << " tau_x " << tx;
          EXPECT_EQ(bits_of(f_rolling[0]), bits_of(mag * 0.0));
        }
}

TEST(RodRodContact, FarPairsAreOnlyThoseThatCannotTouch) {
  // Two rods crossing at several heights and angles: every pair the bound calls far is farther
  // apart than r_i + r_j + 1e-5 (the full test's threshold); the bound skips some pairs and
  // keeps the near ones.
  int far_pairs = 0, kept = 0;
  for (double h : {0.0, 0.015, 0.02, 0.05})
    for (double angle : {0.3, 1.0, 1.57}) {
      RodSystem s;
      s.add_rod(horizontal_rod(12, Vec3(-0.15, 0, 0), Vec3(1, 0, 0)));
      s.add_rod(horizontal_rod(9, Vec3(0.01, -0.1, h), Vec3(std::cos(angle), std::sin(angle), 0),
                               0.008));
      s.finalize();
      std::vector<Rod>& rods = s.rods();
      for (Rod& r : rods) r.update_radius();
      detail::FarPairBound a, b;
      a.update(rods[0]);
      b.update(rods[1]);
      for (int i = 0; i < rods[0].n_elems; ++i)
        for (int j = 0; j < rods[1].n_elems; ++j) {
          const Vec3 d = contact::segment_distance(
              contact::node(rods[0].position, i), contact::element_edge(rods[0], i),
              contact::node(rods[1].position, j), contact::element_edge(rods[1], j));
          const double gap = d.norm() - rods[0].radius[i] - rods[1].radius[j];
          if (a.far(i, b, j)) {
            ++far_pairs;
            EXPECT_GT(gap, 1e-5) << "h " << h << " angle " << angle << " pair " << i << ", " << j;
          } else {
            ++kept;
          }
        }
    }
  EXPECT_GT(far_pairs, 0);
  EXPECT_GT(kept, 0);
}
