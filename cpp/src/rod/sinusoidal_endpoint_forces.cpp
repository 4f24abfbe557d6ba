// Float order follows elastica/external_forces.py (1.0.0): magnitude times the trigonometric
// factor first, then times each direction component.
#include "softkoop/rod/sinusoidal_endpoint_forces.hpp"

#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

EndpointForcesSinusoidal::EndpointForcesSinusoidal(int rod, double start_force_mag,
                                                   double end_force_mag, double ramp_up_time,
                                                   const Vec3& normal, const Vec3& roll)
    : rod_(rod), fs_(start_force_mag), fe_(end_force_mag), ramp_(ramp_up_time), normal_(normal),
      roll_(roll) {
  require(ramp_up_time >= 0 && std::isfinite(ramp_up_time), "ramp_up_time: must be >= 0");
  require(std::isfinite(start_force_mag) && std::isfinite(end_force_mag),
          "start_force_mag/end_force_mag: must be finite");
  require(normal.allFinite() && roll.allFinite(),
          "normal_direction/tangent_direction: must be finite");
}

void EndpointForcesSinusoidal::apply(std::vector<Rod>& rods, double time) {
  Rod& r = rods[rod_];
  auto end = r.external_forces.col(r.n_elems);
  auto start = r.external_forces.col(0);
  if (time < ramp_) {
    const double a = -2.0 * fs_, b = -2.0 * fe_;
    for (int c = 0; c < 3; ++c) {
      start[c] += a * normal_[c];
      end[c] += b * normal_[c];
    }
    return;
  }
  constexpr double kHalfPi = 0.5 * 3.14159265358979323846;
  const double phase = kHalfPi * (time - ramp_);
  const double cs = std::cos(phase), sn = std::sin(phase);
  const double rs = fs_ * cs, ns = fs_ * sn, re = fe_ * cs, ne = fe_ * sn;
  for (int c = 0; c < 3; ++c) {
    start[c] += rs * roll_[c] + ns * normal_[c];
    end[c] += re * roll_[c] + ne * normal_[c];
  }
}

}  // namespace softkoop::rod
