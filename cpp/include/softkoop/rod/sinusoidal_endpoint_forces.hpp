#pragma once
// PyElastica's EndpointForcesSinusoidal (elastica/external_forces.py, 1.0.0): forces on the two
// end nodes, first along −2·n (pull) until ramp_up_time, then rotating in the plane spanned by
// the roll direction r = n × t and n with angular frequency π/2 rad/s.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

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
