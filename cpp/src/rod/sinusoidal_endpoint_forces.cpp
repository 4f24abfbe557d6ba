// Float order follows PyElastica 1.0.0's external-forces definitions: magnitude times the
// trigonometric factor first, then times each direction component.
#include "softkoop/rod/sinusoidal_endpoint_forces.hpp"

#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

void check_sinusoidal_endpoint_arguments(double start_force_mag, double end_force_mag,
                                         double ramp_up_time, const Vec3& normal,
                                         const Vec3& roll) {
  require(ramp_up_time >= 0 && std::isfinite(ramp_up_time), "ramp_up_time: must be >= 0");
  require(std::isfinite(start_force_mag) && std::isfinite(end_force_mag),
          "start_force_mag/end_force_mag: must be finite");
  require(normal.allFinite() && roll.allFinite(), "normal/roll: must be finite");
}

std::pair<Vec3, Vec3> sinusoidal_endpoint_forces_at(double start_force_mag, double end_force_mag,
                                                    double ramp_up_time, const Vec3& normal,
                                                    const Vec3& roll, double time) {
  if (time < ramp_up_time)
    return {(-2.0 * start_force_mag) * normal, (-2.0 * end_force_mag) * normal};
  constexpr double kHalfPi = 0.5 * 3.14159265358979323846;
  const double phase = kHalfPi * (time - ramp_up_time);
  const double cs = std::cos(phase), sn = std::sin(phase);
  return {(start_force_mag * cs) * roll + (start_force_mag * sn) * normal,
          (end_force_mag * cs) * roll + (end_force_mag * sn) * normal};
}

EndpointForcesSinusoidal::EndpointForcesSinusoidal(int rod, double start_force_mag,
                                                   double end_force_mag, double ramp_up_time,
                                                   const Vec3& normal, const Vec3& roll)
    : rod_(rod), fs_(start_force_mag), fe_(end_force_mag), ramp_(ramp_up_time), normal_(normal),
      roll_(roll) {
  check_sinusoidal_endpoint_arguments(start_force_mag, end_force_mag, ramp_up_time, normal, roll);
}

void EndpointForcesSinusoidal::apply(std::vector<Rod>& rods, double time) {
  Rod& r = rods[rod_];
  const auto [start, end] = sinusoidal_endpoint_forces_at(fs_, fe_, ramp_, normal_, roll_, time);
  r.external_forces.col(0) += start;
  r.external_forces.col(r.n_elems) += end;
}

}  // namespace softkoop::rod
