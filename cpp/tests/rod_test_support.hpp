#pragma once
// Shared fixtures of the rod GoogleTests: the ISA list and guard, and the clamped spline-muscle
// arm (the thesis arm of docs/theory/rod.md §10 with the benchmark's forcings).
#include <limits>
#include <memory>
#include <vector>

#include "softkoop/rod/constraint.hpp"
#include "softkoop/rod/damper.hpp"
#include "softkoop/rod/forcing.hpp"
#include "softkoop/rod/isa.hpp"
#include "softkoop/rod/system.hpp"

namespace softkoop::rod::testing {

/// The vector ISAs (AVX2, AVX-512, auto) this CPU and build can run, in that order.
inline std::vector<RodIsa> vector_isas() {
  std::vector<RodIsa> out;
  for (RodIsa isa : {RodIsa::Avx2, RodIsa::Avx512, RodIsa::Auto})
    if (rod_isa_supported(isa)) out.push_back(isa);
  return out;
}

/// Scalar first, then vector_isas(): every path this CPU and build can run.
inline std::vector<RodIsa> all_isas() {
  std::vector<RodIsa> out{RodIsa::Scalar};
  for (RodIsa isa : vector_isas()) out.push_back(isa);
  return out;
}

/// Restores the process-wide ISA when a test ends.
struct IsaGuard {
  RodIsa saved = rod_isa();
  ~IsaGuard() { set_rod_isa(saved); }
};

/// The soft arm's rod: vertical from the origin, radius 0.05 m, 1000 kg/m³, E = 1e7 Pa, G = E/3.
inline RodSpec arm_rod_spec(int n, double length = 1.0) {
  return straight_rod_spec(n, Vec3::Zero(), Vec3(0, 0, 1), Vec3(1, 0, 0), length,
                           VecX::Constant(1, 0.05), VecX::Constant(1, 1000.0), 1e7, 1e7 / 3,
                           27.0 / 28.0);
}

/// The arm clamped at its base, with spline muscles (5 control points, scale `torque`) in the
/// normal and binormal directions, gravity and the damping-constant damper at time step dt;
/// finalized, with the 10 inputs u set if given.
inline RodSystem clamped_muscle_arm(int n, double torque, double dt, const double* u = nullptr) {
  RodSystem s;
  s.add_rod(arm_rod_spec(n));
  s.add_constraint(0, std::make_unique<OneEndFixedBC>(s.rods()[0]));
  const double inf = std::numeric_limits<double>::infinity();
  for (int dir = 0; dir < 2; ++dir)
    s.add_interaction(std::make_unique<SplineMuscleTorques>(0, 5, 1.0, torque, dir, inf, n));
  s.add_interaction(std::make_unique<GravityForces>(0, Vec3(0, 0, -9.81)));
  s.add_damper(0, std::make_unique<AnalyticalLinearDamper>(
                      s.rods()[0], DampingProtocol::DampingConstant, 1.2732, 0.0, dt));
  s.finalize();
  if (u != nullptr) s.set_inputs(u);
  return s;
}

}  // namespace softkoop::rod::testing
