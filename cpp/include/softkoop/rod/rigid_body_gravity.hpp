#pragma once
// PyElastica 1.0.0's `GravityForces` on a free rigid body: F_ext += m g, in registration order
// with the other interactions (elastica/external_forces.py).

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

class RigidBodyGravity final : public Interaction {
 public:
  /// body: index of the system's free body; g: acceleration of gravity (3,) [m/s²], finite.
  RigidBodyGravity(int body, const Vec3& g);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<RigidBodyGravity>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  void apply_with_bodies(std::vector<Rod>& rods, std::vector<RigidBody>& bodies,
                         double time) override;
  std::vector<int> rods() const override { return {}; }
  std::string name() const override { return "GravityForces (rigid body)"; }

 private:
  int body_;
  Vec3 g_;
};

}  // namespace softkoop::rod
