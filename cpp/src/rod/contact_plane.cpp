// Rod–plane contact (Gazzola et al. 2018, eq. 4.8). Every sum, product and branch follows the
// order of elastica/_contact_functions.py and elastica/contact_utils.py (1.0.0) so that the
// trajectories match PyElastica to rounding: the contact switches on thresholds, and a
// different rounding can flip an element's contact state and move the rod visibly.
#include "softkoop/rod/contact_plane.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {
namespace {

/// numpy's sign: −1, 0 or +1 (NaN stays NaN). Written without branches: near rest the sign of
/// a velocity flips unpredictably from element to element.
double sign(double x) {
  const double s = static_cast<double>(x > 0.0) - static_cast<double>(x < 0.0);
  return x == x ? s : x;
}

/// Σ_i a_i b_i accumulated from 0 in component order (PyElastica's _batch_dot).
double dot(double a0, double a1, double a2, double b0, double b1, double b2) {
  double s = 0.0;
  s += a0 * b0;
  s += a1 * b1;
  s += a2 * b2;
  return s;
}

double norm(double a0, double a1, double a2) { return std::sqrt(a0 * a0 + a1 * a1 + a2 * a2); }

/// contact_utils._find_slipping_elements for one element: 1 below the threshold, then a
/// ramp to 0 between one and two thresholds.
double slip_function(double v0, double v1, double v2, double tol) {
  const double a = norm(v0, v1, v2);
  if (std::fabs(a) > tol) return std::fabs(1.0 - std::min(1.0, a / tol - 1.0));
  return 1.0;
}

/// F_ext += element forces f, half to each node of the element (_elements_to_nodes_inplace:
/// component by component, element by element).
void elements_to_nodes(const Mat3X& f, Field3& F) {
  const Index n = f.cols();
  for (int i = 0; i < 3; ++i)
    for (Index k = 0; k < n; ++k) {
      F(i, k) += 0.5 * f(i, k);
      F(i, k + 1) += 0.5 * f(i, k);
    }
}

/// Element total force from the nodal F_int + F_ext (_node_to_element_mass_or_force: the end
/// elements take all of their outer node's force).
void element_total_forces(const Rod& r, Mat3X& out) {
  const int n = r.n_elems;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < n; ++k) {
      const double a = r.internal_forces(i, k) + r.external_forces(i, k);
      const double b = r.internal_forces(i, k + 1) + r.external_forces(i, k + 1);
      out(i, k) = 0.0 + 0.5 * (a + b);
    }
    out(i, 0) += 0.5 * (r.internal_forces(i, 0) + r.external_forces(i, 0));
    out(i, n - 1) += 0.5 * (r.internal_forces(i, n) + r.external_forces(i, n));
  }
}

}  // namespace

RodPlaneContact::RodPlaneContact(int rod, int n_elems, const Plane& plane, double k, double nu)
    : rod_(rod), plane_(plane), k_(k), nu_(nu) {
  require(n_elems >= 1, "n_elems: must be >= 1");
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
  require(plane.origin.allFinite(), "plane_origin: must be finite");
  require(plane.normal.allFinite() && std::fabs(plane.normal.norm() - 1.0) <= 1e-8,
          "plane_normal: must be a unit vector");
  response_mag_.resize(n_elems);
  contact_.assign(static_cast<size_t>(n_elems), 0);
  v_elem_.resize(3, n_elems);
  f_elem_.resize(3, n_elems);
  f_stage_.resize(3, n_elems);
}

RodPlaneContact::RodPlaneContact(int rod, int n_elems, const Plane& plane, double k, double nu,
                                 const AnisotropicFriction& friction)
    : RodPlaneContact(rod, n_elems, plane, k, nu) {
  require(std::isfinite(friction.slip_velocity_tol) && friction.slip_velocity_tol > 0.0,
          "slip_velocity_tol: must be finite and > 0");
  require(friction.static_mu.allFinite() && (friction.static_mu.array() >= 0.0).all(),
          "static_mu_array: the coefficients must be finite and >= 0");
  require(friction.kinetic_mu.allFinite() && (friction.kinetic_mu.array() >= 0.0).all(),
          "kinetic_mu_array: the coefficients must be finite and >= 0");
  has_friction_ = true;
  mu_ = friction;
  axial_.resize(3, n_elems);
  rolling_.resize(3, n_elems);
  f_rolling_.resize(3, n_elems);
  slip_axial_.resize(n_elems);
  slip_rolling_.resize(n_elems);
  v_axial_.resize(n_elems);
  kinetic_mu_.resize(n_elems);
}

void RodPlaneContact::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  if (r.n_elems != response_mag_.size())  // the work arrays were sized for another rod
    throw InvalidArgument(name() + ": built for " + std::to_string(response_mag_.size()) +
                          " elements, rod " + std::to_string(rod_) + " has " +
                          std::to_string(r.n_elems));
  apply_response(r);
  if (has_friction_) apply_friction(r);
}

void RodPlaneContact::apply_response(Rod& r) {
  r.update_radius();  // PyElastica's radius of this stage
  const int n = r.n_elems;
  const Vec3& nh = plane_.normal;
  const Vec3& o = plane_.origin;
  element_total_forces(r, f_elem_);
  for (int k = 0; k < n; ++k) {
    const double fn = dot(nh[0], nh[1], nh[2], f_elem_(0, k), f_elem_(1, k), f_elem_(2, k));
    // Response: the part of the total force pushing into the plane, reversed.
    Vec3 response;
    for (int i = 0; i < 3; ++i) response[i] = fn > 0.0 ? -0.0 : -(nh[i] * fn);
    double x[3];
    for (int i = 0; i < 3; ++i) x[i] = 0.5 * (r.position(i, k + 1) + r.position(i, k)) - o[i];
    const double distance = dot(nh[0], nh[1], nh[2], x[0], x[1], x[2]);
    const double penetration = std::min(distance - r.radius[k], 0.0);
    const double m0 = r.mass[k], m1 = r.mass[k + 1];
    for (int i = 0; i < 3; ++i)
      v_elem_(i, k) = (m1 * r.velocity(i, k + 1) + m0 * r.velocity(i, k)) / (m1 + m0);
    const double vn = dot(nh[0], nh[1], nh[2], v_elem_(0, k), v_elem_(1, k), v_elem_(2, k));
    contact_[k] = !((distance - r.radius[k]) > kSurfaceTol);
    if (!contact_[k]) {
      response_mag_[k] = 0.0;
      f_stage_.col(k).setZero();
      continue;
    }
    for (int i = 0; i < 3; ++i) {
      const double elastic = -k_ * (nh[i] * penetration);
      const double damping = -nu_ * (nh[i] * vn);
      f_stage_(i, k) = response[i] + elastic + damping;
    }
    response_mag_[k] = norm(response[0], response[1], response[2]);
  }
  elements_to_nodes(f_stage_, r.external_forces);
}

void RodPlaneContact::apply_friction(Rod& r) {
  const int n = r.n_elems;
  const Vec3& nh = plane_.normal;
  const double tol = mu_.slip_velocity_tol;
  const double kf = mu_.kinetic_mu[0], kb = mu_.kinetic_mu[1], ks = mu_.kinetic_mu[2];
  const double sf = mu_.static_mu[0], sb = mu_.static_mu[1], ss = mu_.static_mu[2];

  // Kinetic friction, axial then rolling (each added to F_ext before the next is formed).
  Mat3X& f_rolling = f_rolling_;
  // Two passes, each short enough for the processor to overlap consecutive elements (the
  // operations per element are those of one pass, in the same order).
  for (int k = 0; k < n; ++k) {
    // In-plane axial direction: the tangent minus its normal part, normalised (+1e-14).
    const double tn =
        dot(nh[0], nh[1], nh[2], r.tangents(0, k), r.tangents(1, k), r.tangents(2, k));
    double tp[3];
    for (int i = 0; i < 3; ++i) tp[i] = r.tangents(i, k) - nh[i] * tn;
    const double inv = 1.0 / (norm(tp[0], tp[1], tp[2]) + 1e-14);
    double a[3];
    for (int i = 0; i < 3; ++i) axial_(i, k) = a[i] = inv * tp[i];
    const double va = dot(v_elem_(0, k), v_elem_(1, k), v_elem_(2, k), a[0], a[1], a[2]);
    v_axial_[k] = va;
    const double s = sign(va);
    kinetic_mu_[k] = 0.5 * (kf * (1 + s) + kb * (1 - s));
    slip_axial_[k] = slip_function(va * a[0], va * a[1], va * a[2], tol);
    // Rolling direction.
    rolling_(0, k) = a[1] * nh[2] - a[2] * nh[1];
    rolling_(1, k) = a[2] * nh[0] - a[0] * nh[2];
    rolling_(2, k) = a[0] * nh[1] - a[1] * nh[0];
  }
  for (int k = 0; k < n; ++k) {
    const Vec3 a = axial_.col(k), roll = rolling_.col(k), v = v_elem_.col(k);
    const double va = v_axial_[k];
    const Vec3 v_axial(va * a[0], va * a[1], va * a[2]);
    // Slip velocity of the contact point (arm −r n̂) along the rolling direction.
    const Vec3 arm(-nh[0] * r.radius[k], -nh[1] * r.radius[k], -nh[2] * r.radius[k]);
    const Mat3R Q = static_cast<const Rod&>(r).director_at(k);
    const Vec3 w(r.omega(0, k), r.omega(1, k), r.omega(2, k));
    const Vec3 rot = matTvec(Q, cross(w, matvec(Q, arm)));
    const double vr = dot(v[0], v[1], v[2], roll[0], roll[1], roll[2]) +
                      dot(rot[0], rot[1], rot[2], roll[0], roll[1], roll[2]);
    const Vec3 v_roll(vr * roll[0], vr * roll[1], vr * roll[2]);
    slip_rolling_[k] = slip_function(v_roll[0], v_roll[1], v_roll[2], tol);
    // Unit total slip velocity: shares the normal load between the two directions.
    Vec3 u = v_roll + v_axial;
    const double un = norm(u[0] + 1e-14, u[1] + 1e-14, u[2] + 1e-14);
    u /= un;
    const double N = response_mag_[k];
    const double ua = dot(u[0], u[1], u[2], a[0], a[1], a[2]);
    const double ur = dot(u[0], u[1], u[2], roll[0], roll[1], roll[2]);
    for (int i = 0; i < 3; ++i) {
      f_stage_(i, k) =
          contact_[k] ? -((1.0 - slip_axial_[k]) * kinetic_mu_[k] * N * ua * a[i]) : 0.0;
      f_rolling(i, k) = contact_[k] ? -((1.0 - slip_rolling_[k]) * ks * N * ur * roll[i]) : 0.0;
    }
  }
  elements_to_nodes(f_stage_, r.external_forces);
  elements_to_nodes(f_rolling, r.external_forces);
  for (int k = 0; k < n; ++k) {
    const Vec3 arm(-nh[0] * r.radius[k], -nh[1] * r.radius[k], -nh[2] * r.radius[k]);
    const Vec3 t = matvec(Mat3R(r.director_at(k)), cross(arm, f_rolling.col(k)));
    for (int i = 0; i < 3; ++i) r.external_torques(i, k) = r.external_torques(i, k) + t[i];
  }

  // Static friction: the element totals now include the kinetic friction.
  element_total_forces(r, f_elem_);
  for (int k = 0; k < n; ++k) {
    const double fa =
        dot(f_elem_(0, k), f_elem_(1, k), f_elem_(2, k), axial_(0, k), axial_(1, k), axial_(2, k));
    const double s = sign(fa);
    const double smu = 0.5 * (sf * (1 + s) + sb * (1 - s));
    const double fmax = slip_axial_[k] * smu * response_mag_[k];
    const double mag = std::min(std::fabs(fa), fmax);
    for (int i = 0; i < 3; ++i) f_stage_(i, k) = contact_[k] ? -(mag * s * axial_(i, k)) : 0.0;
  }
  elements_to_nodes(f_stage_, r.external_forces);
  // Rolling static friction from the element totals formed before the axial static friction.
  for (int k = 0; k < n; ++k) {
    const Mat3R Q = static_cast<const Rod&>(r).director_at(k);
    Vec3 tau;
    for (int i = 0; i < 3; ++i) tau[i] = r.internal_torques(i, k) + r.external_torques(i, k);
    const Vec3 tt = matTvec(Q, tau);
    const double ta = dot(tt[0], tt[1], tt[2], axial_(0, k), axial_(1, k), axial_(2, k));
    const double fr = dot(f_elem_(0, k), f_elem_(1, k), f_elem_(2, k), rolling_(0, k),
                          rolling_(1, k), rolling_(2, k));
    const double rk = r.radius[k];
    const double noslip = -((rk * fr - 2.0 * ta) / 3.0 / rk);
    const double fmax = slip_rolling_[k] * ss * response_mag_[k];
    const double mag = std::min(std::fabs(noslip), fmax) * sign(noslip);
    for (int i = 0; i < 3; ++i) f_stage_(i, k) = contact_[k] ? mag * rolling_(i, k) : 0.0;
  }
  elements_to_nodes(f_stage_, r.external_forces);
  for (int k = 0; k < n; ++k) {
    const Vec3 arm(-nh[0] * r.radius[k], -nh[1] * r.radius[k], -nh[2] * r.radius[k]);
    const Vec3 t = matvec(Mat3R(r.director_at(k)), cross(arm, f_stage_.col(k)));
    for (int i = 0; i < 3; ++i) r.external_torques(i, k) = r.external_torques(i, k) + t[i];
  }
}

}  // namespace softkoop::rod
