#include "softkoop/rod/rigid_body_gravity.hpp"

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

RigidBodyGravity::RigidBodyGravity(int body, const Vec3& g) : body_(body), g_(g) {
  require(g.allFinite(), "acc_gravity: must have 3 finite entries");
  require(body >= 0, "body: index must be >= 0");
}

void RigidBodyGravity::apply(std::vector<Rod>&, double) {
  require(false, "GravityForces on a rigid body: the system has no free bodies");
}

void RigidBodyGravity::apply_with_bodies(std::vector<Rod>&, std::vector<RigidBody>& bodies,
                                         double) {
  RigidBody& b = bodies.at(body_);
  for (int i = 0; i < 3; ++i) b.external_forces[i] += g_[i] * b.mass;
}

}  // namespace softkoop::rod
