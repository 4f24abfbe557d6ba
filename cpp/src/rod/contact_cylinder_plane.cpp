// Every product and branch follows `_calculate_contact_forces_cylinder_plane` (1.0.0).
#include "softkoop/rod/contact_cylinder_plane.hpp"

#include <algorithm>
#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

namespace {
constexpr double kSurfaceTol = 1.0e-4;  // [m], PyElastica's surface_tol
}

CylinderPlaneContact::CylinderPlaneContact(int body, const Vec3& origin, const Vec3& normal,
                                           double k, double nu)
    : body_(body), origin_(origin), normal_(normal), k_(k), nu_(nu) {
  require(body >= 0, "body: index must be >= 0");
  require(origin.allFinite() && normal.allFinite(), "plane: origin and normal must be finite");
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
}

void CylinderPlaneContact::apply(std::vector<Rod>&, double) {
  require(false, "CylinderPlaneContact: the system has no free bodies");
}

void CylinderPlaneContact::apply_with_bodies(std::vector<Rod>&, std::vector<RigidBody>& bodies,
                                             double) {
  RigidBody& b = bodies.at(body_);
  const Vec3& n = normal_;
  auto dot = [&](const Vec3& a) { return n[0] * a[0] + n[1] * a[1] + n[2] * a[2]; };
  const double f_n = dot(b.external_forces);
  const double gap = dot(b.position - origin_) - b.length / 2;
  if (gap > kSurfaceTol) return;  // not in contact: no response
  const double penetration = std::min(gap, 0.0);
  const double v_n = dot(b.velocity);
  Vec3 total;
  for (int i = 0; i < 3; ++i) {
    const double response = f_n > 0.0 ? 0.0 : -(n[i] * f_n);  // only a push into the plane
    const double elastic = -k_ * (n[i] * penetration);
    const double damping = -nu_ * (n[i] * v_n);
    total[i] = response + elastic + damping;
  }
  b.external_forces += total;
}

}  // namespace softkoop::rod
