// GoogleTest for the rod engine core: kernels, construction, determinism, no allocation in step().
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/rod/simulate.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

// Count heap allocations while `g_counting` is set (replaces the global operator new; this
// catches every allocation, not only Eigen's, and works in any build type incl. sanitizers).
static std::atomic<bool> g_counting{false};
static std::atomic<long> g_allocations{0};
void* operator new(std::size_t n) {
  if (g_counting.load()) ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

RodSystem arm_system() { return clamped_muscle_arm(20, 20.0, 1e-4); }

}  // namespace

TEST(RodKernels, RotationIsExpOfMinusSkew) {
  // R(u) Q with Q = I equals exp(−[u]×): check against Rodrigues for a small and a large angle
  for (double scale : {1e-4, 0.7}) {
    const double w[3] = {0.3, -1.2, 0.5};
    Mat3R Q = Mat3R::Identity();
    rotate_in_place(Q, scale, w);
    Vec3 u = scale * Vec3(w[0], w[1], w[2]);
    const double th = u.norm();
    Vec3 k = u / th;
    Mat3R K;
    K << 0, -k[2], k[1], k[2], 0, -k[0], -k[1], k[0], 0;
    Mat3R R = Mat3R::Identity() - std::sin(th) * K + (1 - std::cos(th)) * K * K;
    EXPECT_LT((Q - R).cwiseAbs().maxCoeff(), 1e-14)
        << "scale " << scale;  // round-off of two formulas
  }
}

TEST(RodKernels, InverseRotateInvertsRotate) {
  for (double scale : {1e-3, 0.2, 1.5}) {
    const double w[3] = {0.2, 0.4, -0.9};
    Mat3R Q0 = Mat3R::Identity();
    Mat3R Q1 = Q0;
    rotate_in_place(Q1, scale, w);
    const Vec3 u = inv_rotate(Q0, Q1);
    EXPECT_LT((u - scale * Vec3(w[0], w[1], w[2])).cwiseAbs().maxCoeff(), 1e-12)
        << "scale " << scale;
  }
}

TEST(RodKernels, NotAKnotSplineReproducesCubics) {
  NotAKnotSpline sp;
  VecX X(7), Y(7);
  for (int i = 0; i < 7; ++i) {
    X[i] = i / 6.0;
    Y[i] = 1 - 2 * X[i] + 3 * X[i] * X[i] - 4 * X[i] * X[i] * X[i];
  }
  sp.fit(X, Y);
  for (double s : {0.05, 0.33, 0.71, 1.0, 1.1}) {
    const double want = 1 - 2 * s + 3 * s * s - 4 * s * s * s;
    EXPECT_NEAR(sp(s), want, 1e-12) << s;
  }
}

TEST(RodModel, StraightRodInitialisation) {
  Rod r(arm_rod_spec(10));
  const double A = M_PI * 0.05 * 0.05, l = 0.1;
  EXPECT_NEAR(r.mass[0], 1000 * A * l / 2, 1e-15);
  EXPECT_NEAR(r.mass[5], 1000 * A * l, 1e-14);
  EXPECT_NEAR(r.shear_matrix[3](0, 0), 27.0 / 28.0 * 1e7 / 3 * A, 1e-9);
  EXPECT_NEAR(r.bend_matrix[3](2, 2), 1e7 / 3 * A * A / (2 * M_PI), 1e-9);
  EXPECT_LT(r.sigma.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(r.kappa.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(r.director_at(0).row(1).dot(Vec3(0, 1, 0).transpose()), 1.0,
              1e-15);  // d2 = t × d1 = e_y
}

TEST(RodModel, BadInputThrowsInvalidArgument) {
  EXPECT_THROW(straight_rod_spec(1, Vec3::Zero(), Vec3(0, 0, 1), Vec3(1, 0, 0), 1.0,
                                 VecX::Constant(1, 0.1), VecX::Constant(1, 1.0), 1, 1, 1),
               InvalidArgument);
  EXPECT_THROW(straight_rod_spec(5, Vec3::Zero(), Vec3(0, 0, 2), Vec3(1, 0, 0), 1.0,
                                 VecX::Constant(1, 0.1), VecX::Constant(1, 1.0), 1, 1, 1),
               InvalidArgument);
  EXPECT_THROW(straight_rod_spec(5, Vec3::Zero(), Vec3(0, 0, 1), Vec3(0, 0, 1), 1.0,
                                 VecX::Constant(1, 0.1), VecX::Constant(1, 1.0), 1, 1, 1),
               InvalidArgument);
  RodSystem s;
  RodSpec bad = arm_rod_spec(5);
  bad.radius[2] = -1;
  EXPECT_THROW(s.add_rod(bad), InvalidArgument);
  s.add_rod(arm_rod_spec(5));
  s.add_rod(arm_rod_spec(5));
  EXPECT_THROW(resolve_joint_end(s.rods(), 0, 7, "first_rod"), InvalidArgument);
  auto e = resolve_joint_end(s.rods(), 0, -1, "first_rod");
  EXPECT_EQ(e.node, 5);
  EXPECT_EQ(e.elem, 4);
  EXPECT_THROW(FreeJoint(e, e, 1.0, 0.0), InvalidArgument);
}

TEST(RodSystem, CopiesAreIndependentAndDeterministic) {
  RodSystem a = arm_system();
  double u[10] = {0.3, -0.2, 0.9, 0.1, -0.5, 0.4, 0.4, -0.8, 0.2, 0.0};
  a.set_inputs(u);
  RodSystem b(a);
  for (int i = 0; i < 500; ++i) a.step(1e-4);
  for (int i = 0; i < 500; ++i) b.step(1e-4);
  EXPECT_EQ((a.rods()[0].position - b.rods()[0].position).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_GT((a.rods()[0].position.col(20) - Vec3(0, 0, 1)).norm(), 1e-3);
  EXPECT_NEAR(a.time(), 0.05, 1e-15);
}

TEST(RodSystem, BatchIsIndependentOfThreadCount) {
  RodSystem proto = arm_system();
  const long B = 4, T = 3;
  std::vector<double> U(B * T * 10);
  for (size_t i = 0; i < U.size(); ++i) U[i] = std::sin(0.37 * i);
  SimulationOptions opt;
  opt.steps_per_sample = 50;
  opt.dt = 1e-4;
  Recording rec;
  rec.tracking = {{0, 20}, {0, 10}};
  std::vector<double> y1(B * (T + 1) * 6), y2(y1.size());
  rec.tracking_out = y1.data();
  simulate_batch(proto, U.data(), B, T, opt, rec, 1);
  rec.tracking_out = y2.data();
  simulate_batch(proto, U.data(), B, T, opt, rec, 3);
  EXPECT_EQ(y1, y2);
}

TEST(RodSystem, DivergenceThrowsSimulationDiverged) {
  RodSystem s = arm_system();
  s.rods()[0].velocity(1, 7) = std::numeric_limits<double>::quiet_NaN();
  s.step(1e-4);
  try {
    s.check_finite();
    FAIL() << "expected SimulationDiverged";
  } catch (const SimulationDiverged& e) {
    EXPECT_EQ(e.rod(), 0);
    EXPECT_EQ(e.step(), 1);
  }
}

TEST(RodSystem, CheckAfterStepAgreesWithTheExactCheck) {
  // check_finite_after_step() trusts the last drift's running sum of x, v, ω; it must report
  // the same step and rod as check_finite(), also when a constraint masks the bad value (a NaN
  // written into the clamped node is overwritten and never diverges). Every ISA, both steppers.
  struct Poke {
    const char* what;
    int field;  // 0 position, 1 velocity, 2 omega
    int c, i;
  };
  const Poke pokes[] = {{"velocity of a free node", 1, 1, 7},
                        {"omega", 2, 2, 13},
                        {"position of a free node", 0, 0, 20},
                        {"position of the clamped node", 0, 2, 0},
                        {"velocity of the clamped node", 1, 0, 0}};
  const RodIsa saved = rod_isa();
  for (RodIsa isa : {RodIsa::Scalar, RodIsa::Avx2, RodIsa::Avx512, RodIsa::Auto}) {
    if (!rod_isa_supported(isa)) continue;
    set_rod_isa(isa);
    for (const Poke& p : pokes)
      for (bool pefrl : {false, true}) {
        long at[2] = {-1, -1};
        int rod_at[2] = {-1, -1};
        for (int variant = 0; variant < 2; ++variant) {
          RodSystem s = arm_system();
          for (int k = 0; k < 200 && at[variant] < 0; ++k) {
            if (k == 60) {
              Field3& f = p.field == 0   ? s.rods()[0].position
                          : p.field == 1 ? s.rods()[0].velocity
                                         : s.rods()[0].omega;
              f(p.c, p.i) = std::numeric_limits<double>::quiet_NaN();
            }
            pefrl ? s.step_pefrl(1e-4) : s.step(1e-4);
            try {
              variant == 0 ? s.check_finite() : s.check_finite_after_step();
            } catch (const SimulationDiverged& e) {
              at[variant] = e.step();
              rod_at[variant] = e.rod();
            }
          }
        }
        const std::string what =
            std::string(p.what) + (pefrl ? " PEFRL " : " PositionVerlet ") + rod_isa_name(isa);
        EXPECT_EQ(at[0], at[1]) << what;
        EXPECT_EQ(rod_at[0], rod_at[1]) << what;
        const bool masked = p.i == 0 && p.field != 2;
        EXPECT_EQ(at[0] < 0, masked) << what << " (diverged at " << at[0] << ")";
      }
  }
  set_rod_isa(saved);
}

TEST(RodSystem, StepAllocatesNothingAfterSetup) {
  RodSystem s = arm_system();
  // a two-rod system with every joint type, so joints are covered too
  RodSystem j;
  j.add_rod(arm_rod_spec(8));
  j.add_rod(straight_rod_spec(8, Vec3(0, 0, 1), Vec3(1, 0, 0), Vec3(0, 1, 0), 0.5,
                              VecX::Constant(1, 0.02), VecX::Constant(1, 1000.0), 1e7, 1e7 / 3,
                              27.0 / 28.0));
  auto a = resolve_joint_end(j.rods(), 0, -1, "a"), b = resolve_joint_end(j.rods(), 1, 0, "b");
  j.add_interaction(std::make_unique<FreeJoint>(a, b, 1e3, 0.1));
  j.add_interaction(std::make_unique<HingeJoint>(a, b, 1e3, 0.1, 1.0, Vec3(0, 1, 0)));
  j.add_interaction(
      std::make_unique<FixedJoint>(a, b, 1e3, 0.1, 1.0, 0.01, relative_rotation(j.rods(), a, b)));
  j.add_interaction(std::make_unique<UniformForces>(1, Vec3(0, 1, 0)));
  j.add_constraint(0, std::make_unique<OneEndFixedBC>(j.rods()[0]));
  j.add_damper(1, std::make_unique<AnalyticalLinearDamper>(j.rods()[1], DampingProtocol::Physical,
                                                           0.1, 0.01, 1e-4));
  j.finalize();
  double u[10] = {0.3, -0.2, 0.9, 0.1, -0.5, 0.4, 0.4, -0.8, 0.2, 0.0};
  s.set_inputs(u);
  s.step(1e-4);  // first call fits the spline (sized at construction)
  j.step(1e-4);
  g_allocations = 0;
  g_counting = true;
  for (int i = 0; i < 200; ++i) {
    if (i == 100) {
      u[0] = -0.7;  // input change: the spline is refitted in place
      s.set_inputs(u);
    }
    s.step(1e-4);
    s.step_pefrl(1e-4);
    s.check_finite();
    j.step(1e-4);
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
}
