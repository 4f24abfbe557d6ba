// GoogleTest for the PyElastica operators added for softkoop.elastica, on closed-form cases
// (the bit-level comparison with pyelastica 1.0.0 is in tests/elastica/):
// EndpointForcesSinusoidal, SlenderBodyTheory, HelicalBucklingBC, LaplaceDissipationFilter,
// and the constraint/damper pass of a restart.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/helical_buckling_bc.hpp"
#include "softkoop/rod/laplace_dissipation_filter.hpp"
#include "softkoop/rod/restart_constraints.hpp"
#include "softkoop/rod/ring_periodic_boundary.hpp"
#include "softkoop/rod/sinusoidal_endpoint_forces.hpp"
#include "softkoop/rod/slender_body_theory.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<Rod> one_rod(int n) {
  std::vector<Rod> rods;
  rods.emplace_back(arm_rod_spec(n));
  rods[0].compute_geometry_and_strains();
  rods[0].external_forces.setZero();
  return rods;
}

}  // namespace

TEST(EndpointForcesSinusoidal, PullsAlongMinusTwoNormalThenRotates) {
  auto rods = one_rod(6);
  const Vec3 n(0, 1, 0), roll(1, 0, 0);
  EndpointForcesSinusoidal f(0, 2.0, 3.0, 0.5, n, roll);
  f.apply(rods, 0.25);
  const Rod& r = rods[0];
  EXPECT_EQ(r.external_forces.col(0), Vec3(0, -4.0, 0));
  EXPECT_EQ(r.external_forces.col(6), Vec3(0, -6.0, 0));
  rods[0].external_forces.setZero();
  f.apply(rods, 1.5);  // phase π/2: all along n
  EXPECT_NEAR(rods[0].external_forces(1, 6), 3.0, 1e-15);
  EXPECT_NEAR(rods[0].external_forces(0, 6), 0.0, 1e-15);
  rods[0].external_forces.setZero();
  f.apply(rods, 0.5);  // phase 0: all along the roll direction
  EXPECT_EQ(rods[0].external_forces.col(0), Vec3(2.0, 0, 0));
  EXPECT_THROW(EndpointForcesSinusoidal(0, 1, 1, -1.0, n, roll), InvalidArgument);
}

TEST(SlenderBodyTheory, DragOfARigidTranslationIsHalfAlongTheTangent) {
  auto rods = one_rod(8);  // along z
  Rod& r = rods[0];
  const double mu = 2.0;
  SlenderBodyTheory sbt(0, mu);
  double L = 0.0;
  for (int k = 0; k < r.n_elems; ++k) L += r.lengths[k];
  for (int axis : {2, 0}) {  // along the tangent, then across it
    r.external_forces.setZero();
    r.velocity.setZero();
    r.velocity.row(axis).setConstant(0.3);
    sbt.apply(rods, 0.0);
    double total = 0.0, expected = 0.0;
    for (int i = 0; i < r.n_nodes(); ++i) total += r.external_forces(axis, i);
    for (int k = 0; k < r.n_elems; ++k) {
      const double radius = std::sqrt(r.volume[k] / r.lengths[k] / kPi);
      expected += -4.0 * kPi * mu / std::log(L / radius) * r.lengths[k] * 0.3;
    }
    // |t| = |dx| / (|dx| + 1e-14) (PyElastica's length regularisation): 1 − 8e-14 here, so the
    // tangential factor 1 − ½|t|² is ½ + 8e-14, ~2e-13 relative off the exact ½.
    EXPECT_NEAR(total, axis == 2 ? 0.5 * expected : expected, 1e-12 * std::abs(expected));
    EXPECT_LT(total, 0.0);  // it opposes the motion
  }
  EXPECT_THROW(SlenderBodyTheory(0, -1.0), InvalidArgument);
}

TEST(HelicalBucklingBC, DrivesTheEndsThenHoldsThem) {
  auto rods = one_rod(5);
  Rod& r = rods[0];
  const Vec3 s(0, 0, 0.1), w(0, 0, 2.0), xs(0, 0, 0.05), xe(0, 0, 0.95);
  const Mat3R Q = Mat3R::Identity();
  HelicalBucklingBC bc(1.0, xs, xe, Q, Q, s, w);
  const Field3 before = r.position;
  bc.constrain_values(r, 1.0);  // not after twisting_time yet: nothing
  EXPECT_EQ(r.position, before);
  bc.constrain_rates(r, 1.0);
  EXPECT_EQ(r.velocity.col(0), s);
  EXPECT_EQ(r.velocity.col(5), Vec3(-s));
  EXPECT_EQ(r.omega.col(4), Vec3(-w));
  bc.constrain_values(r, 1.0 + 1e-9);
  EXPECT_EQ(r.position.col(0), xs);
  EXPECT_EQ(r.position.col(5), xe);
  bc.constrain_rates(r, 1.0 + 1e-9);
  EXPECT_TRUE(r.velocity.col(0).isZero(0.0) && r.omega.col(4).isZero(0.0));
  EXPECT_THROW(HelicalBucklingBC(0.0, xs, xe, Q, Q, s, w), InvalidArgument);
}

TEST(LaplaceDissipationFilter, KeepsUniformRatesAndRemovesTheHighestMode) {
  auto rods = one_rod(10);
  Rod& r = rods[0];
  LaplaceDissipationFilter first(r, 1), third(r, 3);
  r.velocity.setConstant(0.7);
  r.omega.setConstant(-0.2);
  third.dampen_rates(r);
  EXPECT_TRUE(r.velocity.isApproxToConstant(0.7, 0.0));
  EXPECT_TRUE(r.omega.isApproxToConstant(-0.2, 0.0));
  for (int i = 0; i < r.n_nodes(); ++i) r.velocity.col(i).setConstant(i % 2 ? 1.0 : -1.0);
  first.dampen_rates(r);  // one Laplacian: the alternating mode is its eigenvector (value 1)
  for (int i = 1; i + 1 < r.n_nodes(); ++i) EXPECT_EQ(r.velocity(0, i), 0.0) << i;
  EXPECT_EQ(r.velocity(0, 0), -1.0);  // the ends are left alone
  EXPECT_THROW(LaplaceDissipationFilter(r, 0), InvalidArgument);
}

TEST(ConstrainAfterRestart, AppliesConstraintsAndEveryDamperOnce) {
  RodSystem s;
  s.add_rod(arm_rod_spec(6));
  const Vec3 zero = Vec3::Zero();
  s.add_constraint(0, std::make_unique<HelicalBucklingBC>(1.0, zero, zero, Mat3R::Identity(),
                                                          Mat3R::Identity(), Vec3(0, 0, 1), zero));
  s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(s.rods()[0], DampingProtocol::Uniform,
                                                           10.0, 0.0, 0.01));
  s.finalize();
  s.rods()[0].velocity.setConstant(1.0);
  const double t = s.time();
  constrain_after_restart(s, 0.5);
  const double decay = std::exp(-10.0 * 0.01);
  EXPECT_DOUBLE_EQ(s.rods()[0].velocity(0, 3), decay);        // damped once
  EXPECT_DOUBLE_EQ(s.rods()[0].velocity(2, 0), 1.0 * decay);  // driven end, then damped
  EXPECT_DOUBLE_EQ(s.rods()[0].velocity(2, 6), -1.0 * decay);
  EXPECT_EQ(s.time(), t);  // the clock is the caller's
}

TEST(RingPeriodicBoundary, GhostsCopyTheRealEntriesAndSurviveTheDampers) {
  auto rods = one_rod(7);  // a padded ring of n = 5 elements
  Rod& r = rods[0];
  const int n = 5;
  for (int i = 0; i < r.n_nodes(); ++i) {
    r.position.col(i).setConstant(i);
    r.velocity.col(i).setConstant(10.0 + i);
  }
  for (int k = 0; k < r.n_elems; ++k) {
    r.director.col(k).setConstant(k);
    r.omega.col(k).setConstant(20.0 + k);
  }
  RingPeriodicBoundary sync(r);
  RingGhostRates restore(&sync);
  sync.constrain_values(r, 0.0);
  sync.constrain_rates(r, 0.0);
  // nodes [n−1 | 0 … n−1 | 0 1] = padded [n | 1 … n | 1 2]; elements [n | 1 … n | 1]
  EXPECT_EQ(r.position(0, 0), n);
  EXPECT_EQ(r.position(0, n + 1), 1);
  EXPECT_EQ(r.position(0, n + 2), 2);
  EXPECT_EQ(r.director(4, 0), n);
  EXPECT_EQ(r.director(4, n + 1), 1);
  EXPECT_EQ(r.velocity(2, n + 2), 12.0);
  EXPECT_EQ(r.omega(1, 0), 20.0 + n);
  r.velocity *= 0.5;  // a damper acting on every entry
  r.omega *= 0.5;
  restore.dampen_rates(r);
  EXPECT_EQ(r.velocity(0, n + 1), 11.0);  // ghosts as the sync left them
  EXPECT_EQ(r.omega(0, n + 1), 21.0);
  EXPECT_EQ(r.velocity(0, 1), 5.5);  // real entries damped
  EXPECT_THROW(sync.clone(), NotImplemented);
}
