// GoogleTest: the vectorised rod kernels (AVX2, AVX-512) give the same results as the scalar
// reference path. The vector kernels perform the scalar IEEE operations lane by lane without
// FMA, so the comparison is exact (bit-identical), on the single kernels with random states that
// reach every branch (small/large rotation angles, the three θ/sin θ ranges, the three c^e
// ranges, partial blocks) and on whole trajectories (arm, odd element counts, a joined grid).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <vector>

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

// Every array a kernel writes, flattened, with a name for the failure message.
std::vector<std::pair<std::string, std::vector<double>>> snapshot(const Rod& r) {
  std::vector<std::pair<std::string, std::vector<double>>> out;
  auto add = [&](const std::string& name, const double* p, Index n) {
    out.emplace_back(name, std::vector<double>(p, p + n));
  };
  add("position", r.position.data(), r.position.size());
  add("velocity", r.velocity.data(), r.velocity.size());
  add("omega", r.omega.data(), r.omega.size());
  add("director", r.director.data(), r.director.size());
  add("lengths", r.lengths.data(), r.lengths.size());
  add("tangents", r.tangents.data(), r.tangents.size());
  add("dilatation", r.dilatation.data(), r.dilatation.size());
  add("voronoi_dilatation", r.voronoi_dilatation.data(), r.voronoi_dilatation.size());
  add("dilatation_rate", r.dilatation_rate.data(), r.dilatation_rate.size());
  add("sigma", r.sigma.data(), r.sigma.size());
  add("kappa", r.kappa.data(), r.kappa.size());
  add("internal_stress", r.internal_stress.data(), r.internal_stress.size());
  add("internal_couple", r.internal_couple.data(), r.internal_couple.size());
  add("internal_forces", r.internal_forces.data(), r.internal_forces.size());
  add("internal_torques", r.internal_torques.data(), r.internal_torques.size());
  add("acceleration", r.acceleration.data(), r.acceleration.size());
  add("alpha", r.alpha.data(), r.alpha.size());
  return out;
}

void expect_identical(const Rod& ref, const Rod& got, const std::string& what) {
  const auto a = snapshot(ref), b = snapshot(got);
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].second.size(), b[i].second.size());
    size_t mismatches = 0;
    double worst = 0.0;
    for (size_t j = 0; j < a[i].second.size(); ++j) {
      const double x = a[i].second[j], y = b[i].second[j];
      ASSERT_TRUE(std::isfinite(x)) << what << ": " << a[i].first << " not finite in the reference";
      if (x != y) {
        ++mismatches;
        worst = std::max(worst, std::abs(x - y));
      }
    }
    EXPECT_EQ(mismatches, 0u) << what << ": " << a[i].first
                              << " differs from the scalar path (max |diff| " << worst << ")";
  }
}

// A bent, stretched, rotating rod: random rotations of the directors (angles up to max_angle,
// so the Voronoi log map sees all three θ/sin θ ranges), stretched/compressed nodes, random v, ω.
Rod random_rod(int n, unsigned seed, double max_angle) {
  Rod r(arm_rod_spec(n));
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int k = 0; k < n; ++k) {
    const double w[3] = {U(gen), U(gen), U(gen)};
    const double s =
        max_angle * std::abs(U(gen)) / std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    Mat3R Q = r.director_at(k);
    rotate_in_place(Q, s, w);
    r.director_at(k) = Q;
  }
  for (Index i = 0; i < r.position.size(); ++i) r.position.data()[i] += 0.01 * U(gen);
  for (Index i = 0; i < r.velocity.size(); ++i) r.velocity.data()[i] = U(gen);
  for (Index i = 0; i < r.omega.size(); ++i) r.omega.data()[i] = 50.0 * U(gen);
  r.external_forces.setRandom();
  r.external_torques.setRandom();
  return r;
}

}  // namespace

TEST(RodIsa, SelectionAndNames) {
  EXPECT_TRUE(rod_isa_supported(RodIsa::Scalar));
  EXPECT_EQ(rod_isa_name(RodIsa::Avx2), "avx2");
  IsaGuard guard;
  set_rod_isa(RodIsa::Scalar);
  EXPECT_EQ(rod_isa(), RodIsa::Scalar);
  for (RodIsa isa : vector_isas()) {
    set_rod_isa(isa);
    EXPECT_EQ(rod_isa(), isa);
  }
  if (vector_isas().empty()) GTEST_SKIP() << "no vector ISA on this CPU/build";
}

TEST(RodIsa, InternalForcesMatchScalarOnRandomStates) {
  IsaGuard guard;
  int checked = 0;
  for (RodIsa isa : vector_isas())
    for (int n : {2, 3, 4, 5, 7, 8, 9, 10, 13, 16, 17, 20, 31, 32, 45})
      for (double max_angle : {1e-3, 0.05, 0.3, 1.5}) {
        Rod ref = random_rod(n, 17u + n, max_angle);
        Rod got = ref;
        set_rod_isa(RodIsa::Scalar);
        ref.compute_internal_forces_and_torques();
        ref.update_dynamics(1e-4);
        set_rod_isa(isa);
        got.compute_internal_forces_and_torques();
        got.update_dynamics(1e-4);
        expect_identical(ref, got,
                         rod_isa_name(isa) + " forces n_e=" + std::to_string(n) +
                             " angle=" + std::to_string(max_angle));
        ++checked;
      }
  if (!checked) GTEST_SKIP() << "no vector ISA on this CPU/build";
}

TEST(RodIsa, KinematicsMatchScalarForSmallAndLargeAngles) {
  IsaGuard guard;
  int checked = 0;
  for (RodIsa isa : vector_isas())
    for (int n : {2, 5, 8, 11, 20, 37})
      for (double prefac :
           {5e-5, 1e-3, 0.05}) {  // θ² = (prefac·|ω|)² from ~1e-5 (series) to > 1e-4
        Rod ref = random_rod(n, 99u + n, 0.3);
        Rod got = ref;
        set_rod_isa(RodIsa::Scalar);
        ref.update_kinematics(prefac);
        set_rod_isa(isa);
        got.update_kinematics(prefac);
        expect_identical(ref, got,
                         rod_isa_name(isa) + " kinematics n_e=" + std::to_string(n) +
                             " prefac=" + std::to_string(prefac));
        ++checked;
      }
  if (!checked) GTEST_SKIP() << "no vector ISA on this CPU/build";
}

TEST(RodIsa, DamperMatchesScalarInAllExponentRanges) {
  IsaGuard guard;
  int checked = 0;
  for (RodIsa isa : vector_isas())
    for (int n : {2, 3, 7, 10, 20, 33})
      for (auto protocol : {DampingProtocol::DampingConstant, DampingProtocol::Physical}) {
        Rod ref(arm_rod_spec(n));
        std::mt19937_64 gen(5u + n);
        std::uniform_real_distribution<double> U(-1.0, 1.0);
        for (Index i = 0; i < ref.omega.size(); ++i) ref.omega.data()[i] = U(gen);
        for (Index i = 0; i < ref.velocity.size(); ++i) ref.velocity.data()[i] = U(gen);
        // dilatations from 1 ± 1e-4 (short series) to 1 ± 0.6 (pow): y = (e − 1) log c
        for (int k = 0; k < n; ++k)
          ref.dilatation[k] = 1.0 + U(gen) * std::pow(10.0, -4.0 + 4.0 * std::abs(U(gen)));
        Rod got = ref;
        AnalyticalLinearDamper d1(ref, protocol, 1.27, 0.3, 1e-4), d2 = d1;
        set_rod_isa(RodIsa::Scalar);
        d1.dampen_rates(ref);
        set_rod_isa(isa);
        d2.dampen_rates(got);
        expect_identical(ref, got, rod_isa_name(isa) + " damper n_e=" + std::to_string(n));
        ++checked;
      }
  if (!checked) GTEST_SKIP() << "no vector ISA on this CPU/build";
}

TEST(RodIsa, KickConsumingExternalLoadsEqualsKickThenZeroing) {
  // PositionVerlet's step zeroes F_ext, C_ext inside the kick (update_dynamics(dt, true)); it
  // must equal the separate kick + zero_external() on every path, scalar included.
  IsaGuard guard;
  std::vector<RodIsa> isas = vector_isas();
  isas.push_back(RodIsa::Scalar);
  for (RodIsa isa : isas)
    for (int n : {2, 3, 5, 8, 10, 13, 33}) {
      set_rod_isa(isa);
      Rod ref = random_rod(n, 7u + n, 0.3);
      ref.compute_internal_forces_and_torques();
      Rod got = ref;
      ref.update_dynamics(1e-4);
      ref.zero_external();
      got.update_dynamics(1e-4, true);
      const std::string what = rod_isa_name(isa) + " consume n_e=" + std::to_string(n);
      expect_identical(ref, got, what);
      for (Index i = 0; i < got.external_forces.size(); ++i)
        ASSERT_EQ(got.external_forces.data()[i], 0.0) << what;
      for (Index i = 0; i < got.external_torques.size(); ++i)
        ASSERT_EQ(got.external_torques.data()[i], 0.0) << what;
    }
}

TEST(RodIsa, FinitenessTestFindsEveryNonFiniteEntry) {
  IsaGuard guard;
  std::vector<RodIsa> isas = vector_isas();
  isas.push_back(RodIsa::Scalar);
  const double bad[2] = {std::numeric_limits<double>::quiet_NaN(),
                         -std::numeric_limits<double>::infinity()};
  for (RodIsa isa : isas)
    for (int n : {2, 5, 10, 33}) {
      set_rod_isa(isa);
      Rod r = random_rod(n, 3u + n, 0.3);
      EXPECT_TRUE(r.is_finite());
      Field3* fields[3] = {&r.position, &r.velocity, &r.omega};
      for (Field3* f : fields)
        for (Index i = 0; i < f->size(); i += 3)
          for (double b : bad) {
            const double keep = f->data()[i];
            f->data()[i] = b;
            EXPECT_FALSE(r.is_finite()) << rod_isa_name(isa) << " n_e=" << n << " entry " << i;
            f->data()[i] = keep;
          }
      // finite entries whose sum overflows: the exact fallback still says finite
      r.velocity.setConstant(std::numeric_limits<double>::max());
      EXPECT_TRUE(r.is_finite()) << rod_isa_name(isa);
    }
}

namespace {

RodSystem arm(int n, double torque) {
  const double u[10] = {0.6, -0.4, 0.8, 0.2, -0.7, 0.3, 0.5, -0.6, 0.9, -0.2};
  return clamped_muscle_arm(n, torque, 1e-4, u);
}

RodSystem two_by_two_grid() {
  // 12 rods of 10 elements on a 2x2 lattice (vertical and horizontal lines), FreeJoints at the
  // shared ends, bottom row clamped, a uniform out-of-plane force on every rod.
  RodSystem s;
  const double L = 0.1;
  std::vector<std::pair<int, int>>
      ends;  // rod index → (start node id, end node id) on the 3x3 lattice
  auto id = [](int i, int j) { return 3 * j + i; };
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 2; ++j) {  // vertical
      RodSpec sp = straight_rod_spec(10, Vec3(i * L, 0, j * L), Vec3(0, 0, 1), Vec3(1, 0, 0), L,
                                     VecX::Constant(1, 0.005), VecX::Constant(1, 1000.0), 1e6,
                                     1e6 / 3, 27.0 / 28.0);
      s.add_rod(sp);
      ends.emplace_back(id(i, j), id(i, j + 1));
    }
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 2; ++i) {  // horizontal
      RodSpec sp = straight_rod_spec(10, Vec3(i * L, 0, j * L), Vec3(1, 0, 0), Vec3(0, 0, 1), L,
                                     VecX::Constant(1, 0.005), VecX::Constant(1, 1000.0), 1e6,
                                     1e6 / 3, 27.0 / 28.0);
      s.add_rod(sp);
      ends.emplace_back(id(i, j), id(i + 1, j));
    }
  for (int a = 0; a < s.n_rods(); ++a)
    for (int b = a + 1; b < s.n_rods(); ++b)
      for (int ea = 0; ea < 2; ++ea)
        for (int eb = 0; eb < 2; ++eb) {
          const int na = ea ? ends[a].second : ends[a].first,
                    nb = eb ? ends[b].second : ends[b].first;
          if (na != nb) continue;
          const JointEnd ja = resolve_joint_end(s.rods(), a, ea ? -1 : 0, "joint");
          const JointEnd jb = resolve_joint_end(s.rods(), b, eb ? -1 : 0, "joint");
          s.add_interaction(std::make_unique<FreeJoint>(ja, jb, 1e4, 0.01));
        }
  for (int r = 0; r < s.n_rods(); ++r) {
    if (ends[r].first < 3 && ends[r].second < 3)
      s.add_constraint(r, std::make_unique<OneEndFixedBC>(s.rods()[r]));
    s.add_interaction(std::make_unique<UniformForces>(r, Vec3(0, 0.05 * (r + 1), 0)));
    s.add_damper(r, std::make_unique<AnalyticalLinearDamper>(s.rods()[r], DampingProtocol::Uniform,
                                                             2.0, 0.0, 1e-5));
  }
  s.finalize();
  return s;
}

void expect_same_trajectory(const std::function<RodSystem()>& make, double dt, int steps,
                            const std::string& what) {
  IsaGuard guard;
  set_rod_isa(RodIsa::Scalar);
  RodSystem ref = make();
  for (int i = 0; i < steps; ++i) ref.step(dt);
  ref.check_finite();
  for (RodIsa isa : vector_isas()) {
    set_rod_isa(isa);
    RodSystem got = make();
    for (int i = 0; i < steps; ++i) got.step(dt);
    for (int r = 0; r < ref.n_rods(); ++r)
      expect_identical(ref.rods()[r], got.rods()[r],
                       rod_isa_name(isa) + " " + what + " rod " + std::to_string(r));
  }
}

}  // namespace

TEST(RodIsa, ArmTrajectoriesAreBitIdentical) {
  if (vector_isas().empty()) GTEST_SKIP() << "no vector ISA on this CPU/build";
  for (int n :
       {20, 7, 13,
        40})  // 7 and 13 elements leave partial 4- and 8-wide blocks; 40 ≥ kAutoAvx512MinElements
    expect_same_trajectory([n] { return arm(n, n == 20 ? 40.0 : 15.0); }, 1e-4, 1500,
                           "arm n_e=" + std::to_string(n));
}

TEST(RodIsa, DamperFoldedIntoTheKickIsBitIdentical) {
  // RodSystem folds a rod's only damper into the vector kick when its rate constraints commute
  // with the scaling; the scalar path runs it after the constraints. Physical protocol (per-node
  // factors) with a masked GeneralConstraint (folded), and with a rotational mask (not folded).
  if (vector_isas().empty()) GTEST_SKIP() << "no vector ISA on this CPU/build";
  for (bool rotational : {false, true})
    for (int n : {6, 11, 24}) {
      auto make = [n, rotational] {
        RodSystem s;
        s.add_rod(arm_rod_spec(n));
        s.add_constraint(0, std::make_unique<GeneralConstraint>(
                                s.rods()[0], std::vector<int>{0},
                                rotational ? std::vector<int>{0} : std::vector<int>{},
                                std::array<bool, 3>{true, false, true},
                                std::array<bool, 3>{false, true, false}, false));
        const double inf = std::numeric_limits<double>::infinity();
        s.add_interaction(std::make_unique<SplineMuscleTorques>(0, 5, 1.0, 10.0, 0, inf, n));
        s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0.3, 0, -9.81)));
        s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                            s.rods()[0], DampingProtocol::Physical, 0.05, 1e-4, 1e-4));
        s.finalize();
        const double u[5] = {0.6, -0.4, 0.8, 0.2, -0.7};
        s.set_inputs(u);
        return s;
      };
      expect_same_trajectory(make, 1e-4, 800,
                             std::string(rotational ? "rotational mask" : "translational mask") +
                                 " n_e=" + std::to_string(n));
    }
}

TEST(RodIsa, GridTrajectoryIsBitIdentical) {
  if (vector_isas().empty()) GTEST_SKIP() << "no vector ISA on this CPU/build";
  expect_same_trajectory(two_by_two_grid, 1e-5, 800, "2x2 grid");
}

TEST(RodIsa, KickDampingWithSharedAndDistinctFactorsIsBitIdentical) {
  // The folded kick evaluates c^e once for ω_1 and ω_2 when the damper's d1 and d2 factors are
  // the same numbers (I1 = I2, every preset rod), per row otherwise. The distinct case is made
  // by changing the damper's view of J⁻¹_22 before building it (the dynamics keep their own copy).
  {
    Rod r(arm_rod_spec(10));
    kernels::KickDamping kd;
    ASSERT_TRUE(AnalyticalLinearDamper(r, DampingProtocol::DampingConstant, 1.0, 0.0, 1e-4)
                    .kick_damping(kd));
    EXPECT_TRUE(kd.shared01);
    for (auto& Ji : r.inv_mass_moi) Ji(1, 1) *= 1.3;
    ASSERT_TRUE(AnalyticalLinearDamper(r, DampingProtocol::DampingConstant, 1.0, 0.0, 1e-4)
                    .kick_damping(kd));
    EXPECT_FALSE(kd.shared01);
  }
  if (vector_isas().empty()) GTEST_SKIP() << "no vector ISA on this CPU/build";
  for (bool distinct : {false, true})
    for (int n : {6, 11, 24, 53}) {
      auto make = [n, distinct] {
        RodSystem s;
        s.add_rod(arm_rod_spec(n));
        s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
        const double inf = std::numeric_limits<double>::infinity();
        s.add_interaction(std::make_unique<SplineMuscleTorques>(0, 5, 1.0, 30.0, 0, inf, n));
        s.add_interaction(std::make_unique<SplineMuscleTorques>(0, 5, 1.0, 30.0, 1, inf, n));
        Rod damper_view = s.rods()[0];
        if (distinct)
          for (auto& Ji : damper_view.inv_mass_moi) Ji(1, 1) *= 1.3;
        s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                            damper_view, DampingProtocol::DampingConstant, 1.2732, 0.0, 1e-4));
        s.finalize();
        const double u[10] = {0.9, -0.4, 0.8, 0.2, -0.7, -0.5, 0.3, 0.9, -0.8, 0.1};
        s.set_inputs(u);
        return s;
      };
      expect_same_trajectory(make, 1e-4, 800,
                             std::string(distinct ? "distinct" : "shared") +
                                 " d1/d2 damping n_e=" + std::to_string(n));
    }
}
