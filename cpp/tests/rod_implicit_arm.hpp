#pragma once
// The muscle arm under the implicit midpoint, for the implicit stepper's tests.
#include "softkoop/rod/implicit.hpp"
#include "rod_test_support.hpp"

namespace softkoop::rod::testing {

/// The clamped muscle arm of clamped_muscle_arm (n elements, torque scale 80, every input at
/// 0.3) advanced for `span` seconds at steps of `dt` by the implicit midpoint with `opt`:
/// its node positions at the end; `stats` gets the stepper's counters.
inline Field3 implicit_arm_end_positions(int n, double dt, double span, const ImplicitOptions& opt,
                                         ImplicitStats& stats) {
  double u[10];
  for (double& v : u) v = 0.3;
  RodSystem s = clamped_muscle_arm(n, 80.0, dt, u);
  ImplicitMidpoint im(s, opt);
  im.advance(span, dt);
  stats = im.stats();
  return Field3(s.rods()[0].position);
}

}  // namespace softkoop::rod::testing
