// Integration of a free rigid body; the order of every sum follows
// elastica/rigidbody/rigid_body_base.py and the rod stepper operators (1.0.0).
#include "softkoop/rod/rigid_body.hpp"

#include "softkoop/common/checks.hpp"
#include "softkoop/detail/rod_rotation_kernels.hpp"

namespace softkoop::rod {

void RigidBody::validate(const std::string& name) const {
  require(position.allFinite() && velocity.allFinite() && omega.allFinite() &&
              directors.allFinite(),
          name + ": position, velocity, omega and directors must be finite");
  require(std::isfinite(mass) && mass > 0.0, name + ": mass must be finite and > 0");
  require(inertia.allFinite() && inv_inertia.allFinite(),
          name + ": the (inverse) mass second moment of inertia must be finite");
  require(radius > 0.0 && length > 0.0, name + ": radius and length must be > 0");
}

void RigidBody::update_kinematics(double prefac) {
  for (int i = 0; i < 3; ++i) position[i] += prefac * velocity[i];
  rotate_in_place(directors, prefac, omega.data());
}

void RigidBody::update_dynamics(double prefac) {
  for (int i = 0; i < 3; ++i) acceleration[i] = external_forces[i] / mass;
  Vec3 j_omega, transport;
  for (int i = 0; i < 3; ++i)
    j_omega[i] = inertia(i, 0) * omega[0] + inertia(i, 1) * omega[1] + inertia(i, 2) * omega[2];
  transport[0] = j_omega[1] * omega[2] - j_omega[2] * omega[1];
  transport[1] = j_omega[2] * omega[0] - j_omega[0] * omega[2];
  transport[2] = j_omega[0] * omega[1] - j_omega[1] * omega[0];
  for (int i = 0; i < 3; ++i) transport[i] += external_torques[i];
  for (int i = 0; i < 3; ++i)
    alpha[i] = inv_inertia(i, 0) * transport[0] + inv_inertia(i, 1) * transport[1] +
               inv_inertia(i, 2) * transport[2];
  for (int i = 0; i < 3; ++i) velocity[i] += prefac * acceleration[i];
  for (int i = 0; i < 3; ++i) omega[i] += prefac * alpha[i];
}

bool RigidBody::is_finite() const {
  return position.allFinite() && velocity.allFinite() && omega.allFinite() &&
         directors.allFinite();
}

}  // namespace softkoop::rod
