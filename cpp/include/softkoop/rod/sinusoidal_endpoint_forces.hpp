#pragma once
// PyElastica's EndpointForcesSinusoidal (PyElastica 1.0.0's external-forces definitions): forces on the two
// end nodes, first along −2·n (pull) until ramp_up_time, then rotating in the plane spanned by
// the roll direction r = n × t and n with angular frequency π/2 rad/s.

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// InvalidArgument naming the argument unless the magnitudes [N] and the normal and roll
/// directions (3,) are finite and ramp_up_time [s] is >= 0.
void check_sinusoidal_endpoint_arguments(double start_force_mag, double end_force_mag,
                                         double ramp_up_time, const Vec3& normal, const Vec3& roll);

/// The (start, end) node forces [N, lab] of the profile below at `time` [s]; shared by the rod
/// and the rigid-body forms so both keep PyElastica's float order.
std::pair<Vec3, Vec3> sinusoidal_endpoint_forces_at(double start_force_mag, double end_force_mag,
                                                    double ramp_up_time, const Vec3& normal,
                                                    const Vec3& roll, double time);

/// F_0 += f_s·u(t), F_last += f_e·u(t), with u(t) = −2 n for t < T and
/// u(t) = cos(π/2 (t − T)) r + sin(π/2 (t − T)) n after (lab frame, [N]).
class EndpointForcesSinusoidal final : public Interaction {
 public:
  /// start/end magnitudes [N], ramp_up_time T [s] (>= 0), normal n and roll r (3,) as given.
  EndpointForcesSinusoidal(int rod, double start_force_mag, double end_force_mag,
                           double ramp_up_time, const Vec3& normal, const Vec3& roll);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<EndpointForcesSinusoidal>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override { return "EndpointForcesSinusoidal"; }

 private:
  int rod_;
  double fs_, fe_, ramp_;
  Vec3 normal_, roll_;
};

}  // namespace softkoop::rod
