// Rod contact with a static cylinder or sphere. Every sum, product and branch follows
// elastica/_contact_functions.py and elastica/contact_utils.py (1.0.0).
#include "softkoop/rod/contact_rigid_body.hpp"

#include <algorithm>
#include <cmath>

#include "softkoop/common/checks.hpp"
#include "softkoop/rod/contact_geometry.hpp"

namespace softkoop::rod {

using contact::dot3;
using contact::element_edge;
using contact::norm3;

RodRigidBodyContact::RodRigidBodyContact(int rod, const StaticBody& body, double k, double nu,
                                         double velocity_damping, double friction, int free_body)
    : rod_(rod), free_body_(free_body), body_(body), k_(k), nu_(nu), c_v_(velocity_damping), mu_(friction) {
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
  require(std::isfinite(velocity_damping) && velocity_damping >= 0.0,
          "velocity_damping_coefficient: must be finite and >= 0");
  require(std::isfinite(friction) && friction >= 0.0,
          "friction_coefficient: must be finite and >= 0");
  require(body.center.allFinite() && body.directors.allFinite(),
          "rigid body: position and directors must be finite");
  require(body.radius > 0.0 && body.length > 0.0, "rigid body: radius and length must be > 0");
}

bool RodRigidBodyContact::pruned(const Rod& r) const {
  double lo[3], hi[3];
  if (body_.shape == StaticBody::Shape::Sphere) {
    // The rod's node box grown by its largest radius only, against the sphere's box.
    contact::rod_aabb(r, lo, hi, false);
    for (int i = 0; i < 3; ++i)
      if (body_.center[i] + body_.radius < lo[i] || body_.center[i] - body_.radius > hi[i])
        return true;
    return false;
  }
  // The rod's grown box against the cylinder's box |Qᵀ (R, R, L/2)|.
  contact::rod_aabb(r, lo, hi, true);
  const double local[3] = {body_.radius, body_.radius, 0.5 * body_.length};
  for (int i = 0; i < 3; ++i) {
    double w = 0.0;
    for (int j = 0; j < 3; ++j) w += body_.directors(j, i) * local[j];
    w = std::fabs(w);
    if (body_.center[i] + w < lo[i] || body_.center[i] - w > hi[i]) return true;
  }
  return false;
}

void RodRigidBodyContact::apply(std::vector<Rod>& rods, double) {
  require(free_body_ < 0, "RodRigidBodyContact: a free body needs the system's bodies");
  contact(rods[rod_], Vec3::Zero(), nullptr);
}

void RodRigidBodyContact::apply_with_bodies(std::vector<Rod>& rods, std::vector<RigidBody>& bodies,
                                            double) {
  if (free_body_ < 0) {
    contact(rods[rod_], Vec3::Zero(), nullptr);
    return;
  }
  RigidBody& b = bodies.at(free_body_);
  body_.center = b.position;
  body_.directors = b.directors;
  contact(rods[rod_], b.velocity, &b);
}

void RodRigidBodyContact::contact(Rod& r, const Vec3& body_velocity, RigidBody* free) {
  r.update_radius();  // PyElastica's radius of this stage
  const int n = r.n_elems;
  if (pruned(r)) return;
  const bool sphere = body_.shape == StaticBody::Shape::Sphere;
  // The cylinder's axis segment starts at its lower tip; a sphere is its centre.
  Vec3 tip = body_.center, e_axis;
  for (int i = 0; i < 3; ++i) {
    const double axis = body_.directors(2, i);
    if (!sphere) tip[i] = body_.center[i] - 0.5 * body_.length * axis;
    e_axis[i] = body_.length * axis;
  }
  Vec3 total_force = Vec3::Zero(), total_torque = Vec3::Zero();
  for (int k = 0; k < n; ++k) {
    const double radii_sum = r.radius[k] + body_.radius;
    const double length_sum = r.lengths[k] + (sphere ? 2 * body_.radius : body_.length);
    Vec3 x;
    for (int i = 0; i < 3; ++i) x[i] = 0.5 * (r.position(i, k + 1) + r.position(i, k));
    if (norm3(x - tip) >= radii_sum + length_sum) continue;
    double s = 0.0;
    Vec3 d = sphere ? contact::point_distance(x, element_edge(r, k), tip)
                    : contact::segment_distance(x, element_edge(r, k), tip, e_axis, &s);
    const double dlen = norm3(d);
    d /= dlen;
    const double gamma = radii_sum - dlen;
    if (gamma < -1e-5) continue;
    const double mask = gamma > 0.0 ? 1.0 : 0.0;
    Vec3 v, vn, net;
    for (int i = 0; i < 3; ++i)
      v[i] = body_velocity[i] - 0.5 * (r.velocity(i, k) + r.velocity(i, k + 1));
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
    if (free != nullptr) {
      Vec3 twice;
      for (int i = 0; i < 3; ++i) twice[i] = 2.0 * net[i];
      total_force += twice;
      if (!sphere) {
        Vec3 arm;
        for (int i = 0; i < 3; ++i) arm[i] = (tip[i] + s * e_axis[i]) - body_.center[i];
        total_torque[0] += arm[1] * twice[2] - arm[2] * twice[1];
        total_torque[1] += arm[2] * twice[0] - arm[0] * twice[2];
        total_torque[2] += arm[0] * twice[1] - arm[1] * twice[0];
      }
    }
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
  if (free == nullptr) return;
  free->external_forces += total_force;
  if (!sphere) {
    // PyElastica adds Q τ_lab: the torque in the body frame.
    for (int i = 0; i < 3; ++i)
      free->external_torques[i] += body_.directors(i, 0) * total_torque[0] +
                                   body_.directors(i, 1) * total_torque[1] +
                                   body_.directors(i, 2) * total_torque[2];
  }
}

}  // namespace softkoop::rod
