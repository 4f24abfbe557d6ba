#pragma once
// Contact of a rod with a rigid cylinder or sphere, with the semantics and floating-point order
// of PyElastica 1.0.0's `RodCylinderContact` / `RodSphereContact`
// (elastica/_contact_functions.py). A body held by a FixedConstraint (zero velocity, fixed pose)
// is a StaticBody: the forces on it are discarded by its constraint, so only the rod's side is
// computed. A free body (RodSystem::add_body) is read at every evaluation, its velocity enters
// the relative velocity, and it receives the reaction.
//
// Per rod element (PyElastica takes the element centre as the start of its segment l_k t_k):
// the shortest distance d to the cylinder's axis segment (the sphere's centre), overlap
// γ = r_k + R − |d|; where
// γ > −1e-5 m, a spring k·γ and a damper −ν (v·d̂) d̂ act along d̂ (halved, only where γ > 0),
// plus a friction force against the slip velocity, min(c_v |v_slip|, μ |F_n|). Added to the
// element's nodes with PyElastica's 2/3, 4/3 end weights.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

/// A rigid body that does not move: a cylinder (centre [m], directors with axis d3, radius and
/// length [m]) or a sphere (centre, radius; length = 2·radius, as PyElastica sets it).
struct StaticBody {
  enum class Shape { Cylinder, Sphere };
  Shape shape = Shape::Cylinder;
  Vec3 center = Vec3::Zero();
  Mat3R directors = Mat3R::Identity();  ///< rows d1, d2, d3 (lab components)
  double radius = 0.0;
  double length = 0.0;
};

/// RodCylinderContact / RodSphereContact against a static or free body. k [N/m], nu [N·s/m],
/// velocity_damping [N·s/m], friction (Coulomb coefficient), all finite and >= 0.
class RodRigidBodyContact final : public Interaction {
 public:
  /// `free_body` >= 0: the body is the system's free rigid body of that index (RodSystem::add_body;
  /// `body` then gives its shape, radius and length): its pose and velocity are read at every
  /// evaluation and the reaction (Σ 2 F_k on the body, torque Q Σ (p_k − x_c) × 2 F_k about its
  /// centre for a cylinder, p_k the contact point on its axis) is added to its loads.
  RodRigidBodyContact(int rod, const StaticBody& body, double k, double nu, double velocity_damping,
                      double friction, int free_body = -1);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<RodRigidBodyContact>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  void apply_with_bodies(std::vector<Rod>& rods, std::vector<RigidBody>& bodies,
                         double time) override;
  std::vector<int> rods() const override { return {rod_}; }
  std::string name() const override {
    return body_.shape == StaticBody::Shape::Sphere ? "RodSphereContact" : "RodCylinderContact";
  }
  bool reads_workspace() const override { return true; }

 private:
  /// True if the broad-phase boxes of the rod and the body do not overlap.
  bool pruned(const Rod& r) const;
  /// The contact forces on the rod; `free` (or nullptr for a static body) gets the reaction.
  void contact(Rod& r, const Vec3& body_velocity, RigidBody* free);

  int rod_;
  int free_body_;
  StaticBody body_;  // a free body's pose is copied in at each evaluation
  double k_, nu_, c_v_, mu_;
};

}  // namespace softkoop::rod
