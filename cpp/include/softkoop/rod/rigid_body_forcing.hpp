#pragma once
// PyElastica 1.0.0's rod forcings as they act on a free rigid body (PyElastica 1.0.0's
// external-forces definitions, whose classes take a rod or a rigid body). A body has one node and one element, so the
// first and the last node are the same: EndpointForces and EndpointForcesSinusoidal add both
// their start and end forces to it, UniformForces adds its force and takes back the two halves
// PyElastica removes at the end nodes (a net zero up to rounding, kept in PyElastica's order),
// and UniformTorques adds the lab-frame torque turned into the body frame, Q·τ.
// (GravityForces: rigid_body_gravity.hpp.)

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

class RigidBodyForcing final : public Interaction {
 public:
  enum class Kind { EndpointForces, UniformForces, UniformTorques, EndpointForcesSinusoidal };

  /// EndpointForces: F += start·f(t), then F += end·f(t), f(t) = min(1, t / ramp_up_time);
  /// start, end (3,) [N], ramp_up_time [s] > 0.
  static RigidBodyForcing endpoint_forces(int body, const Vec3& start, const Vec3& end,
                                          double ramp_up_time);
  /// UniformForces: F += f, F −= f/2, F −= f/2 with f = force (3,) [N].
  static RigidBodyForcing uniform_forces(int body, const Vec3& force);
  /// UniformTorques: τ_body += Q·τ, τ (3,) [N·m] in the lab frame.
  static RigidBodyForcing uniform_torques(int body, const Vec3& torque);
  /// EndpointForcesSinusoidal: F += f_s·u(t), then F += f_e·u(t), with u(t) = −2 n for
  /// t < T and cos(π/2 (t − T)) r + sin(π/2 (t − T)) n after; magnitudes [N], T [s] >= 0,
  /// normal n and roll r (3,) as given.
  static RigidBodyForcing endpoint_forces_sinusoidal(int body, double start_force_mag,
                                                     double end_force_mag, double ramp_up_time,
                                                     const Vec3& normal, const Vec3& roll);

  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<RigidBodyForcing>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  void apply_with_bodies(std::vector<Rod>& rods, std::vector<RigidBody>& bodies,
                         double time) override;
  std::vector<int> rods() const override { return {}; }
  std::string name() const override;

 private:
  RigidBodyForcing(Kind kind, int body) : kind_(kind), body_(body) {}
  /// A forcing of one finite vector v (named `what` in the error).
  static RigidBodyForcing with_vector(Kind kind, int body, const Vec3& v, const char* what);
  Kind kind_;
  int body_;
  Vec3 a_ = Vec3::Zero(), b_ = Vec3::Zero();  // start/end force, force, torque, or normal/roll
  double s_ = 0.0, e_ = 0.0, ramp_ = 0.0;     // magnitudes and ramp-up time
};

}  // namespace softkoop::rod
