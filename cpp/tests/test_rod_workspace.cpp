// Steps that skip the diagnostic workspace (RodSystem::step(dt, workspace = false)): the state
// and every array the dynamics reads are bit-identical to full steps, a loop that ends with a
// full step leaves every workspace array exactly as full steps would, and a front-end hook
// (which may read anything) forces full steps. Checked for every ISA this CPU supports.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/frontend_hooks.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/joint.hpp"
#include "softkoop/rod/simulate.hpp"
#include "softkoop/rod/system.hpp"
#include "rod_test_support.hpp"

using namespace softkoop;
using namespace softkoop::rod;
using namespace softkoop::rod::testing;

namespace {

// The benchmark arm: clamped, two spline muscles, gravity, the damper folded into the kick.
RodSystem arm_system(int n, double dt) {
  const double u[10] = {0.6, -0.4, 0.9, 0.1, -0.5, 0.4, 0.8, -0.8, 0.2, -0.3};
  return clamped_muscle_arm(n, 40.0, dt, u);
}

// Two rods joined end to start by a FreeJoint, the second with the physical damper protocol.
RodSystem joined_system() {
  RodSystem j;
  j.add_rod(arm_rod_spec(12));
  j.add_rod(straight_rod_spec(9, Vec3(0, 0, 1), Vec3(1, 0, 0), Vec3(0, 1, 0), 0.5,
                              VecX::Constant(1, 0.02), VecX::Constant(1, 1000.0), 1e7, 1e7 / 3,
                              27.0 / 28.0));
  auto a = resolve_joint_end(j.rods(), 0, -1, "a"), b = resolve_joint_end(j.rods(), 1, 0, "b");
  j.add_interaction(std::make_unique<FreeJoint>(a, b, 1e3, 0.1));
  j.add_interaction(std::make_unique<UniformForces>(1, Vec3(0, 3, 1)));
  j.add_interaction(std::make_unique<UniformTorques>(0, Vec3(0.5, 0, 0.2)));
  j.add_constraint(0, std::make_unique<OneEndFixedBC>(j.rods()[0]));
  j.add_damper(1, std::make_unique<AnalyticalLinearDamper>(j.rods()[1], DampingProtocol::Physical,
                                                           0.1, 0.01, 1e-4));
  j.finalize();
  return j;
}

using Arrays = std::vector<std::pair<std::string, std::vector<double>>>;

Arrays state_arrays(const Rod& r) {  // everything the dynamics reads across steps
  Arrays out;
  auto add = [&](const char* name, const double* p, Index n) {
    out.emplace_back(name, std::vector<double>(p, p + n));
  };
  add("position", r.position.data(), r.position.size());
  add("velocity", r.velocity.data(), r.velocity.size());
  add("omega", r.omega.data(), r.omega.size());
  add("director", r.director.data(), r.director.size());
  add("lengths", r.lengths.data(), r.lengths.size());
  add("dilatation", r.dilatation.data(), r.dilatation.size());
  add("external_forces", r.external_forces.data(), r.external_forces.size());
  add("external_torques", r.external_torques.data(), r.external_torques.size());
  return out;
}

Arrays diagnostic_arrays(const Rod& r) {  // what a lean step may leave unwritten
  Arrays out;
  auto add = [&](const char* name, const double* p, Index n) {
    out.emplace_back(name, std::vector<double>(p, p + n));
  };
  add("tangents", r.tangents.data(), r.tangents.size());
  add("Qt", r.Qt.data(), r.Qt.size());
  add("sigma", r.sigma.data(), r.sigma.size());
  add("internal_stress", r.internal_stress.data(), r.internal_stress.size());
  add("kappa", r.kappa.data(), r.kappa.size());
  add("internal_couple", r.internal_couple.data(), r.internal_couple.size());
  add("dilatation_rate", r.dilatation_rate.data(), r.dilatation_rate.size());
  add("voronoi_dilatation", r.voronoi_dilatation.data(), r.voronoi_dilatation.size());
  add("acceleration", r.acceleration.data(), r.acceleration.size());
  add("alpha", r.alpha.data(), r.alpha.size());
  // A lone rod whose kick folds its damper forms F_int and τ_int inside the kick on lean steps
  // (RodKernelView::stencils_deferred); a workspace step writes them.
  add("internal_forces", r.internal_forces.data(), r.internal_forces.size());
  add("internal_torques", r.internal_torques.data(), r.internal_torques.size());
  return out;
}

void expect_same(const Arrays& a, const Arrays& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].second.size(), b[i].second.size());
    size_t bad = 0;
    for (size_t j = 0; j < a[i].second.size(); ++j) {
      ASSERT_TRUE(std::isfinite(a[i].second[j])) << what << ": " << a[i].first;
      bad += a[i].second[j] != b[i].second[j];
    }
    EXPECT_EQ(bad, 0u) << what << ": " << a[i].first << " differs in " << bad << " entries";
  }
}

void expect_systems_equal(const RodSystem& a, const RodSystem& b, bool diagnostics,
                          const std::string& what) {
  ASSERT_EQ(a.n_rods(), b.n_rods());
  for (int i = 0; i < a.n_rods(); ++i) {
    expect_same(state_arrays(a.rods()[i]), state_arrays(b.rods()[i]),
                what + " rod " + std::to_string(i));
    if (diagnostics)
      expect_same(diagnostic_arrays(a.rods()[i]), diagnostic_arrays(b.rods()[i]),
                  what + " rod " + std::to_string(i) + " (workspace)");
  }
}

}  // namespace

TEST(RodWorkspace, LeanStepsThenOneFullStepEqualFullSteps) {
  IsaGuard guard;
  struct Case {
    std::string name;
    std::function<RodSystem()> make;
    double dt;
  };
  const std::vector<Case> cases = {
      {"arm 2", [] { return arm_system(2, 1e-4); },
       1e-4},  // no interior element: only boundary blocks
      {"arm 3", [] { return arm_system(3, 1e-4); }, 1e-4},  // one interior element, a partial block
      {"arm 20", [] { return arm_system(20, 1e-4); }, 1e-4},
      {"arm 53", [] { return arm_system(53, 1e-4); }, 1e-4},
      {"arm 100", [] { return arm_system(100, 5e-5); }, 5e-5},
      {"joined rods", [] { return joined_system(); }, 1e-4},
  };
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    for (const Case& c : cases)
      for (bool pefrl : {false, true}) {
        const std::string what =
            c.name + (pefrl ? " PEFRL " : " PositionVerlet ") + rod_isa_name(isa);
        RodSystem full = c.make(), lean = c.make();
        const int steps = 300;
        for (int i = 0; i < steps; ++i) {
          const bool last = i + 1 == steps;
          if (pefrl) {
            full.step_pefrl(c.dt);
            lean.step_pefrl(c.dt, last);
          } else {
            full.step(c.dt);
            lean.step(c.dt, last);
          }
          if (i == steps / 2) expect_systems_equal(full, lean, false, what + " (mid-run state)");
        }
        full.check_finite();
        expect_systems_equal(full, lean, true, what);
      }
  }
}

TEST(RodWorkspace, VectorKernelsSkipTheDiagnosticsOnLeanSteps) {
  // The skip is real where it is implemented (the vector kernels): a lean step leaves σ, κ, a
  // stale while the state moves on; the scalar reference path always writes them.
  IsaGuard guard;
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    RodSystem s = arm_system(40, 1e-4);
    for (int i = 0; i < 50; ++i) s.step(1e-4);
    const Arrays before = diagnostic_arrays(s.rods()[0]);
    const Field3 x_before = s.rods()[0].position;
    s.step(1e-4, false);
    EXPECT_GT((s.rods()[0].position - x_before).cwiseAbs().maxCoeff(), 0.0);
    const Arrays after = diagnostic_arrays(s.rods()[0]);
    const bool any_vector = rod_isa_supported(RodIsa::Avx2) || rod_isa_supported(RodIsa::Avx512);
    const bool vector_path = isa == RodIsa::Auto ? any_vector : isa != RodIsa::Scalar;
    for (size_t i = 0; i < before.size(); ++i)
      EXPECT_EQ(before[i].second == after[i].second, vector_path)
          << rod_isa_name(isa) << ": " << before[i].first;
  }
}

TEST(RodWorkspace, HookForcingSeesTheWorkspaceOfEveryStep) {
  // A front-end hook may read any array, so a system with one writes the workspace on every
  // step even when asked not to: the hook sees the same σ, κ with and without the request.
  IsaGuard guard;
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    std::vector<double> seen[2];
    RodSystem hooked[2];
    for (int k = 0; k < 2; ++k) {
      RodSystem& h = hooked[k];
      h.add_rod(arm_rod_spec(24));
      h.add_constraint(0, std::make_unique<OneEndFixedBC>(h.rods()[0]));
      h.add_interaction(std::make_unique<GravityForces>(0, Vec3(0.3, 0, -9.81)));
      std::vector<double>* out = &seen[k];
      RodSystem* self = &h;
      h.add_interaction(std::make_unique<HookForcing>(
          0,
          [out, self](double) {
            const Rod& r = self->rods()[0];
            out->push_back(r.sigma.sum() + r.kappa.sum() + r.tangents.sum() +
                           r.dilatation_rate.sum());
          },
          "probe"));
      h.finalize();
    }
    for (int i = 0; i < 40; ++i) {
      hooked[0].step(1e-4);
      hooked[1].step(1e-4, false);
    }
    ASSERT_EQ(seen[0].size(), 40u);
    EXPECT_EQ(seen[0], seen[1]) << rod_isa_name(isa);
    expect_systems_equal(hooked[0], hooked[1], true, "hooked " + rod_isa_name(isa));
  }
}

TEST(RodWorkspace, SimulateLeavesTheFullWorkspace) {
  // simulate() writes the workspace on each sample's last step only; the recorded trajectory
  // and the final arrays equal those of plain full steps.
  IsaGuard guard;
  for (RodIsa isa : all_isas()) {
    set_rod_isa(isa);
    RodSystem sim = arm_system(30, 1e-4), ref = arm_system(30, 1e-4);
    SimulationOptions opt;
    opt.dt = 1e-4;
    opt.steps_per_sample = 25;
    const long T = 6;
    const double u[10] = {0.6, -0.4, 0.9, 0.1, -0.5, 0.4, 0.8, -0.8, 0.2, -0.3};
    std::vector<double> U;
    for (long t = 0; t < T; ++t) U.insert(U.end(), u, u + 10);
    Recording rec;
    rec.tracking = {{0, -1}};
    std::vector<double> y((T + 1) * 3);
    rec.tracking_out = y.data();
    simulate(sim, U.data(), T, opt, rec);
    for (long t = 0; t < T; ++t) {
      ref.set_inputs(u);
      for (long k = 0; k < opt.steps_per_sample; ++k) ref.step(opt.dt);
      for (int c = 0; c < 3; ++c)
        EXPECT_EQ(y[(t + 1) * 3 + c], ref.rods()[0].position(c, 30)) << rod_isa_name(isa);
    }
    expect_systems_equal(ref, sim, true, "simulate " + rod_isa_name(isa));
  }
}
