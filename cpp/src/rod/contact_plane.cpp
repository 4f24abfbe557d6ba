// Rod–plane contact (Gazzola et al. 2018, eq. 4.8). Every sum, product and branch follows the
// order of elastica/_contact_functions.py and elastica/contact_utils.py (1.0.0) so that the
// trajectories match PyElastica to rounding: the contact switches on thresholds, and a
// different rounding can flip an element's contact state and move the rod visibly.
#include "softkoop/rod/contact_plane.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "contact_lanes.hpp"
#include "softkoop/common/checks.hpp"

namespace softkoop::rod {
namespace {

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

// ---- Anisotropic friction, per element (elastica/_contact_functions.py
// _calculate_contact_forces_rod_plane_with_anisotropic_friction, 1.0.0). Each formula is a
// template over the lane type (contact_lanes.hpp): two elements per instruction, the last one
// of an odd count alone, with the same operations in the same order.

}  // namespace

/// Raw views of the arrays the contact reads and writes. Rod fields are structure of arrays
/// (component c of element k at c·ne + k), the contact's work arrays Eigen column-major
/// (at 3k + c), the directors Q_k(i, j) at (3i + j)·ne + k.
struct PlaneContactArrays {
  int ne;
  const double *nh, *origin;  // plane normal and origin (3)
  double k, nu, surface_tol;
  double tol, kf, kb, ks, sf, sb, ss;
  const double *position, *velocity, *mass;
  const double *tangents, *omega, *Q, *radius, *T_int, *f_elem;
  double *v_elem, *N;
  double* T_ext;
  char* contact;
  double *axial, *rolling, *slip_axial, *slip_rolling, *f_stage, *f_rolling;
};

namespace {

/// f(T, k) for k = 0, 2, 4, … with T = Lane2 (elements k, k + 1), then the odd last element
/// with T = double.
template <class F>
void for_elements(int n, F f) {
  int k = 0;
  for (; k + 2 <= n; k += 2) f(lanes::Lane2{}, k);
  if (k < n) f(0.0, k);
}

template <class T>
struct Vec3T {
  T x[3];
  T operator[](int i) const { return x[i]; }
};

/// Σ_i a_i b_i accumulated from 0 in component order (PyElastica's _batch_dot).
template <class T>
T dot3(const Vec3T<T>& a, const Vec3T<T>& b) {
  T s = lanes::Lanes<T>::splat(0.0);
  s += a[0] * b[0];
  s += a[1] * b[1];
  s += a[2] * b[2];
  return s;
}
template <class T>
T norm3(T a0, T a1, T a2) {
  return lanes::Lanes<T>::sqrt(a0 * a0 + a1 * a1 + a2 * a2);
}
template <class T>
Vec3T<T> cross3(const Vec3T<T>& a, const Vec3T<T>& b) {
  return {{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}};
}
/// Q_k·v (matvec's order).
template <class T>
Vec3T<T> director_times(const PlaneContactArrays& a, int k, const Vec3T<T>& v) {
  using L = lanes::Lanes<T>;
  Vec3T<T> o;
  for (int i = 0; i < 3; ++i)
    o.x[i] = L::load(a.Q + (3 * i) * a.ne, 1, k) * v[0] +
             L::load(a.Q + (3 * i + 1) * a.ne, 1, k) * v[1] +
             L::load(a.Q + (3 * i + 2) * a.ne, 1, k) * v[2];
  return o;
}
/// Q_kᵀ·v (matTvec's order).
template <class T>
Vec3T<T> director_transpose_times(const PlaneContactArrays& a, int k, const Vec3T<T>& v) {
  using L = lanes::Lanes<T>;
  Vec3T<T> o;
  for (int j = 0; j < 3; ++j)
    o.x[j] = L::load(a.Q + j * a.ne, 1, k) * v[0] + L::load(a.Q + (3 + j) * a.ne, 1, k) * v[1] +
             L::load(a.Q + (6 + j) * a.ne, 1, k) * v[2];
  return o;
}
/// Field column k (Eigen column-major 3 x n: stride 3) / rod field (structure of arrays).
template <class T>
Vec3T<T> column(const double* p, int k) {
  using L = lanes::Lanes<T>;
  return {{L::load(p, 3, k), L::load(p + 1, 3, k), L::load(p + 2, 3, k)}};
}
template <class T>
Vec3T<T> soa(const double* p, int ne, int k) {
  using L = lanes::Lanes<T>;
  return {{L::load(p, 1, k), L::load(p + ne, 1, k), L::load(p + 2 * ne, 1, k)}};
}
/// The contact point's arm −r n̂.
template <class T>
Vec3T<T> arm(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const T rk = L::load(a.radius, 1, k);
  return {{-a.nh[0] * rk, -a.nh[1] * rk, -a.nh[2] * rk}};
}
/// contact_utils._find_slipping_elements: 1 below the threshold, then a ramp to 0 between one
/// and two thresholds.
template <class T>
T slip_function(const Vec3T<T>& v, double tol) {
  using L = lanes::Lanes<T>;
  const T one = L::splat(1.0);
  const T s = L::abs(norm3(v[0], v[1], v[2]));
  const T ramp = L::abs(one - lanes::min(one, s / tol - 1.0));
  return L::select(s > tol, ramp, one);
}
/// T_ext,k += Q_k (arm × f).
template <class T>
void add_arm_torque(const PlaneContactArrays& a, int k, const Vec3T<T>& f) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> t = director_times(a, k, cross3(arm<T>(a, k), f));
  for (int i = 0; i < 3; ++i) {
    double* row = a.T_ext + i * a.ne;
    L::store(row, 1, k, L::load(row, 1, k) + t[i]);
  }
}

/// The normal response of one element: the contact flag, the element velocity, the response
/// magnitude N and the element force (response + elastic + damping, zero out of contact).
template <class T>
void normal_response(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> nh{{L::splat(a.nh[0]), L::splat(a.nh[1]), L::splat(a.nh[2])}};
  const T zero = L::splat(0.0);
  const T fn = dot3(nh, column<T>(a.f_elem, k));
  // Response: the part of the total force pushing into the plane, reversed.
  Vec3T<T> response;
  for (int i = 0; i < 3; ++i) response.x[i] = L::select(fn > 0.0, L::splat(-0.0), -(nh[i] * fn));
  const int nn = a.ne + 1;
  Vec3T<T> x, v;
  const T m0 = L::load(a.mass, 1, k), m1 = L::load(a.mass, 1, k + 1);
  for (int i = 0; i < 3; ++i) {
    const double* p = a.position + i * nn;
    x.x[i] = 0.5 * (L::load(p, 1, k + 1) + L::load(p, 1, k)) - a.origin[i];
    const double* q = a.velocity + i * nn;
    v.x[i] = (m1 * L::load(q, 1, k + 1) + m0 * L::load(q, 1, k)) / (m1 + m0);
    L::store(a.v_elem + i, 3, k, v[i]);
  }
  const T gap = dot3(nh, x) - L::load(a.radius, 1, k);
  const T penetration = lanes::min(gap, zero);
  const T vn = dot3(nh, v);
  const auto on = !(gap > a.surface_tol);
  L::store_flag(a.contact, k, on);
  for (int i = 0; i < 3; ++i) {
    const T elastic = -a.k * (nh[i] * penetration);
    const T damping = -a.nu * (nh[i] * vn);
    L::store(a.f_stage + i, 3, k, L::select(on, response[i] + elastic + damping, zero));
  }
  L::store(a.N, 1, k, L::select(on, norm3(response[0], response[1], response[2]), zero));
}

template <class T>
void kinetic_friction(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> nh{{L::splat(a.nh[0]), L::splat(a.nh[1]), L::splat(a.nh[2])}};
  const T zero = L::splat(0.0);
  // In-plane axial direction: the tangent minus its normal part, normalised (+1e-14).
  const Vec3T<T> tg = soa<T>(a.tangents, a.ne, k);
  const T tn = dot3(nh, tg);
  const Vec3T<T> tp{{tg[0] - nh[0] * tn, tg[1] - nh[1] * tn, tg[2] - nh[2] * tn}};
  const T inv = 1.0 / (norm3(tp[0], tp[1], tp[2]) + 1e-14);
  const Vec3T<T> ax{{inv * tp[0], inv * tp[1], inv * tp[2]}};
  const Vec3T<T> v = column<T>(a.v_elem, k);
  const T va = dot3(v, ax);
  const T s = lanes::sign(va);
  const T kmu = 0.5 * (a.kf * (1 + s) + a.kb * (1 - s));
  const Vec3T<T> v_axial{{va * ax[0], va * ax[1], va * ax[2]}};
  const T slip_a = slip_function(v_axial, a.tol);
  // Rolling direction.
  const Vec3T<T> roll{{ax[1] * nh[2] - ax[2] * nh[1], ax[2] * nh[0] - ax[0] * nh[2],
                       ax[0] * nh[1] - ax[1] * nh[0]}};
  // Slip velocity of the contact point along the rolling direction.
  const Vec3T<T> w = soa<T>(a.omega, a.ne, k);
  const Vec3T<T> rot =
      director_transpose_times(a, k, cross3(w, director_times(a, k, arm<T>(a, k))));
  const T vr = dot3(v, roll) + dot3(rot, roll);
  const Vec3T<T> v_roll{{vr * roll[0], vr * roll[1], vr * roll[2]}};
  const T slip_r = slip_function(v_roll, a.tol);
  // Unit total slip velocity: shares the normal load between the two directions.
  Vec3T<T> u{{v_roll[0] + v_axial[0], v_roll[1] + v_axial[1], v_roll[2] + v_axial[2]}};
  const T un = norm3(u[0] + 1e-14, u[1] + 1e-14, u[2] + 1e-14);
  for (int i = 0; i < 3; ++i) u.x[i] = u[i] / un;
  const T N = L::load(a.N, 1, k);
  const T ua = dot3(u, ax), ur = dot3(u, roll);
  const auto on = L::flag(a.contact, k);
  Vec3T<T> f_roll;
  for (int i = 0; i < 3; ++i) {
    L::store(a.axial + i, 3, k, ax[i]);
    L::store(a.rolling + i, 3, k, roll[i]);
    L::store(a.f_stage + i, 3, k, L::select(on, -((1.0 - slip_a) * kmu * N * ua * ax[i]), zero));
    f_roll.x[i] = L::select(on, -((1.0 - slip_r) * a.ks * N * ur * roll[i]), zero);
    L::store(a.f_rolling + i, 3, k, f_roll[i]);
  }
  L::store(a.slip_axial, 1, k, slip_a);
  L::store(a.slip_rolling, 1, k, slip_r);
  add_arm_torque(a, k, f_roll);
}

template <class T>
void static_axial_friction(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> ax = column<T>(a.axial, k);
  const T fa = dot3(column<T>(a.f_elem, k), ax);
  const T s = lanes::sign(fa);
  const T smu = 0.5 * (a.sf * (1 + s) + a.sb * (1 - s));
  const T fmax = L::load(a.slip_axial, 1, k) * smu * L::load(a.N, 1, k);
  const T mag = lanes::min(L::abs(fa), fmax);
  const auto on = L::flag(a.contact, k);
  for (int i = 0; i < 3; ++i)
    L::store(a.f_stage + i, 3, k, L::select(on, -(mag * s * ax[i]), L::splat(0.0)));
}

template <class T>
void static_rolling_friction(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  Vec3T<T> tau;
  for (int i = 0; i < 3; ++i)
    tau.x[i] = L::load(a.T_int + i * a.ne, 1, k) + L::load(a.T_ext + i * a.ne, 1, k);
  const T ta = dot3(director_transpose_times(a, k, tau), column<T>(a.axial, k));
  const Vec3T<T> roll = column<T>(a.rolling, k);
  const T fr = dot3(column<T>(a.f_elem, k), roll);
  const T rk = L::load(a.radius, 1, k);
  const T noslip = -((rk * fr - 2.0 * ta) / 3.0 / rk);
  const T fmax = L::load(a.slip_rolling, 1, k) * a.ss * L::load(a.N, 1, k);
  const T mag = lanes::min(L::abs(noslip), fmax) * lanes::sign(noslip);
  const auto on = L::flag(a.contact, k);
  Vec3T<T> f;
  for (int i = 0; i < 3; ++i) {
    f.x[i] = L::select(on, mag * roll[i], L::splat(0.0));
    L::store(a.f_stage + i, 3, k, f[i]);
  }
  // τ_ext was read above for this element: its own torque is added after (the order of
  // PyElastica's two whole-array passes, element by element).
  add_arm_torque(a, k, f);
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
  element_total_forces(r, f_elem_);
  const PlaneContactArrays a = arrays(r);
  for_elements(r.n_elems, [&](auto t, int k) { normal_response<decltype(t)>(a, k); });
  elements_to_nodes(f_stage_, r.external_forces);
}

PlaneContactArrays RodPlaneContact::arrays(Rod& r) {
  PlaneContactArrays a{};
  a.ne = r.n_elems;
  a.nh = plane_.normal.data();
  a.origin = plane_.origin.data();
  a.k = k_, a.nu = nu_, a.surface_tol = kSurfaceTol;
  a.tol = mu_.slip_velocity_tol;
  a.kf = mu_.kinetic_mu[0], a.kb = mu_.kinetic_mu[1], a.ks = mu_.kinetic_mu[2];
  a.sf = mu_.static_mu[0], a.sb = mu_.static_mu[1], a.ss = mu_.static_mu[2];
  a.position = r.position.data();
  a.velocity = r.velocity.data();
  a.mass = r.mass.data();
  a.tangents = r.tangents.data();
  a.omega = r.omega.data();
  a.Q = r.director.data();
  a.radius = r.radius.data();
  a.T_int = r.internal_torques.data();
  a.T_ext = r.external_torques.data();
  a.v_elem = v_elem_.data();
  a.f_elem = f_elem_.data();
  a.N = response_mag_.data();
  a.contact = contact_.data();
  a.axial = axial_.data();
  a.rolling = rolling_.data();
  a.slip_axial = slip_axial_.data();
  a.slip_rolling = slip_rolling_.data();
  a.f_stage = f_stage_.data();
  a.f_rolling = f_rolling_.data();
  return a;
}

void RodPlaneContact::apply_friction(Rod& r) {
  const int n = r.n_elems;
  const PlaneContactArrays a = arrays(r);

  // Kinetic friction, axial then rolling (each added to F_ext before the next is formed), and
  // the rolling friction's torque.
  for_elements(n, [&](auto t, int k) { kinetic_friction<decltype(t)>(a, k); });
  elements_to_nodes(f_stage_, r.external_forces);
  elements_to_nodes(f_rolling_, r.external_forces);

  // Static friction: the element totals now include the kinetic friction.
  element_total_forces(r, f_elem_);
  for_elements(n, [&](auto t, int k) { static_axial_friction<decltype(t)>(a, k); });
  elements_to_nodes(f_stage_, r.external_forces);
  // Rolling static friction from the element totals formed before the axial static friction.
  for_elements(n, [&](auto t, int k) { static_rolling_friction<decltype(t)>(a, k); });
  elements_to_nodes(f_stage_, r.external_forces);
}

}  // namespace softkoop::rod
