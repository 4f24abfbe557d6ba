// Rod contact with a static cylinder. Every sum, product and branch follows
// elastica/_contact_functions.py and elastica/contact_utils.py (1.0.0).
#include "softkoop/rod/contact_cylinder.hpp"

#include <algorithm>
#include <cmath>

#include "softkoop/common/checks.hpp"
#include "softkoop/rod/contact_geometry.hpp"

namespace softkoop::rod {

using contact::dot3;
using contact::element_edge;
using contact::element_radius;
using contact::norm3;

RodCylinderContact::RodCylinderContact(int rod, const StaticCylinder& cylinder, double k, double nu,
                                       double velocity_damping, double friction)
    : rod_(rod), cyl_(cylinder), k_(k), nu_(nu), c_v_(velocity_damping), mu_(friction) {
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
  require(std::isfinite(velocity_damping) && velocity_damping >= 0.0,
          "velocity_damping_coefficient: must be finite and >= 0");
  require(std::isfinite(friction) && friction >= 0.0,
          "friction_coefficient: must be finite and >= 0");
  require(cylinder.center.allFinite() && cylinder.directors.allFinite(),
          "cylinder: position and directors must be finite");
  require(cylinder.radius > 0.0 && cylinder.length > 0.0,
          "cylinder: radius and length must be > 0");
}

void RodCylinderContact::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  const int n = r.n_elems;
  // Broad phase: the rod's grown box against the cylinder's box |Qᵀ (R, R, L/2)|.
  double lo[3], hi[3];
  contact::rod_aabb(r, lo, hi);
  const double local[3] = {cyl_.radius, cyl_.radius, 0.5 * cyl_.length};
  for (int i = 0; i < 3; ++i) {
    double w = 0.0;
    for (int j = 0; j < 3; ++j) w += cyl_.directors(j, i) * local[j];
    w = std::fabs(w);
    if (cyl_.center[i] + w < lo[i] || cyl_.center[i] - w > hi[i]) return;
  }
  Vec3 tip, e_cyl;
  for (int i = 0; i < 3; ++i) {
    tip[i] = cyl_.center[i] - 0.5 * cyl_.length * cyl_.axis[i];
    e_cyl[i] = cyl_.length * cyl_.axis[i];
  }
  for (int k = 0; k < n; ++k) {
    const double radii_sum = element_radius(r, k) + cyl_.radius;
    const double length_sum = r.lengths[k] + cyl_.length;
    Vec3 x;
    for (int i = 0; i < 3; ++i) x[i] = 0.5 * (r.position(i, k + 1) + r.position(i, k));
    if (norm3(x - tip) >= radii_sum + length_sum) continue;
    Vec3 d = contact::segment_distance(x, element_edge(r, k), tip, e_cyl);
    const double dlen = norm3(d);
    d /= dlen;
    const double gamma = radii_sum - dlen;
    if (gamma < -1e-5) continue;
    const double mask = gamma > 0.0 ? 1.0 : 0.0;
    Vec3 v, vn, net;
    for (int i = 0; i < 3; ++i) v[i] = 0.0 - 0.5 * (r.velocity(i, k) + r.velocity(i, k + 1));
    const double v_d = dot3(v, d);
    for (int i = 0; i < 3; ++i) {
      vn[i] = v_d * d[i];
      const double spring = k_ * gamma * d[i];
      const double damper = -nu_ * vn[i];
      net[i] = 0.5 * mask * (damper + spring);
    }
    // Friction against the slip velocity: the smaller of a viscous and a Coulomb law.
    const Vec3 slip = v - vn;
    const double slip_mag = std::sqrt(slip[0] * slip[0] + slip[1] * slip[1] + slip[2] * slip[2]);
    const double viscous = c_v_ * slip_mag;
    const double coulomb = mu_ * std::sqrt(net[0] * net[0] + net[1] * net[1] + net[2] * net[2]);
    const double f = -std::min(viscous, coulomb);
    for (int i = 0; i < 3; ++i) net[i] += f * (slip[i] / (slip_mag + 1e-14));
    for (int i = 0; i < 3; ++i) {
      if (k == 0) {
        r.external_forces(i, k) -= 2.0 / 3.0 * net[i];
        r.external_forces(i, k + 1) -= 4.0 / 3.0 * net[i];
      } else if (k == n - 1) {
        r.external_forces(i, k) -= 4.0 / 3.0 * net[i];
        r.external_forces(i, k + 1) -= 2.0 / 3.0 * net[i];
      } else {
        r.external_forces(i, k) -= net[i];
        r.external_forces(i, k + 1) -= net[i];
      }
    }
  }
}

}  // namespace softkoop::rod
