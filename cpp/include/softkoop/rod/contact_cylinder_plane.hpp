#pragma once
// PyElastica 1.0.0's `CylinderPlaneContact` (elastica/_contact_functions.py,
// `_calculate_contact_forces_cylinder_plane`; Gazzola et al. 2018, eq. 4.8) on a free rigid
// cylinder: with the distance d = n·(x − x_plane) of the centre of mass minus half the length
// (the model ignores the cylinder's orientation), the plane cancels the part of the body's
// external force pushing into it, adds a spring −k·min(d − L/2, 0) n and a damper −ν (n·v) n,
// and does nothing while d − L/2 > 1e-4 m.

#include <memory>
#include <string>
#include <vector>

#include "softkoop/rod/interaction.hpp"

namespace softkoop::rod {

class CylinderPlaneContact final : public Interaction {
 public:
  /// body: the system's free body index; origin (3,) [m] and unit normal (3,) of the plane;
  /// k [N/m] and nu [N·s/m], finite and >= 0.
  CylinderPlaneContact(int body, const Vec3& origin, const Vec3& normal, double k, double nu);
  std::unique_ptr<Interaction> clone() const override {
    return std::make_unique<CylinderPlaneContact>(*this);
  }
  void apply(std::vector<Rod>& rods, double time) override;
  void apply_with_bodies(std::vector<Rod>& rods, std::vector<RigidBody>& bodies,
                         double time) override;
  std::vector<int> rods() const override { return {}; }
  std::string name() const override { return "CylinderPlaneContact"; }

 private:
  int body_;
  Vec3 origin_, normal_;
  double k_, nu_;
};

}  // namespace softkoop::rod
