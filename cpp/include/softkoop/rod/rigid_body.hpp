#pragma once
// A free rigid body (cylinder or sphere) stepped with the rods, with the semantics of PyElastica
// 1.0.0's `RigidBodyBase` (elastica/rigidbody/rigid_body_base.py): one node at the centre of
// mass, lab-frame position and velocity, directors Q (rows d1, d2, d3), body-frame angular
// velocity ω. The steppers drift it like a rod node (x += h v, Q ← exp(−h [ω]×) Q) and kick it
// with a = F_ext / m and α = J⁻¹ ((J ω) × ω + τ_ext), τ_ext in the body frame.

#include "softkoop/rod/rod.hpp"

namespace softkoop::rod {

struct RigidBody {
  enum class Shape { Cylinder, Sphere };
  Shape shape = Shape::Cylinder;
  // State and loads, each laid out as PyElastica's (3, 1) / (3, 3, 1) arrays.
  Vec3 position = Vec3::Zero();      ///< centre of mass [m], lab
  Vec3 velocity = Vec3::Zero();      ///< [m/s], lab
  Vec3 acceleration = Vec3::Zero();  ///< [m/s²], lab
  Vec3 omega = Vec3::Zero();         ///< [rad/s], body frame
  Vec3 alpha = Vec3::Zero();         ///< [rad/s²], body frame
  Mat3R directors = Mat3R::Identity();
  Vec3 external_forces = Vec3::Zero();   ///< [N], lab
  Vec3 external_torques = Vec3::Zero();  ///< [N·m], body frame
  double mass = 0.0;                     ///< [kg]
  Mat3R inertia = Mat3R::Zero();         ///< J [kg·m²], body frame
  Mat3R inv_inertia = Mat3R::Zero();     ///< J⁻¹
  double radius = 0.0;                   ///< [m]
  double length = 0.0;                   ///< [m]; 2·radius for a sphere, as PyElastica sets it

  /// Throw InvalidArgument naming `name` if the body is not a valid one (finite state, m > 0).
  void validate(const std::string& name) const;
  /// Drift by prefac [s]: x += prefac·v, Q rotated by prefac·ω (the rods' Rodrigues update).
  void update_kinematics(double prefac);
  /// a and α from the current loads, then v += prefac·a, ω += prefac·α.
  void update_dynamics(double prefac);
  void zero_external() {
    external_forces.setZero();
    external_torques.setZero();
  }
  bool is_finite() const;
};

}  // namespace softkoop::rod
