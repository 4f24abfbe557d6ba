#pragma once
// The rod-plane contact's per-element formulas, included by the baseline unit
// (contact_plane.cpp) and by the AVX2 unit (contact_plane_avx2.cpp, four elements per
// instruction inside its ISA region). The formulas have internal linkage, so neither unit's
// instantiations can stand in for the other's at link time.
#include "contact_lanes.hpp"
#include "contact_plane_arrays.hpp"

namespace softkoop::rod {
namespace {

// The helpers and per-element formulas are inlined into the element loops, so that the 3-vectors
// stay in registers (inlining moves no rounding: the units compile without FP contraction).
#define SOFTKOOP_CONTACT_INLINE __attribute__((always_inline)) inline

// ---- Transfers between nodes and elements (elastica/_linalg.py and contact_utils.py, 1.0.0):
// contiguous rows without loop-carried dependence, which the compiler vectorises (in the AVX2
// unit with its instructions).

/// Element total force from the nodal F_int + F_ext (_node_to_element_mass_or_force: the end
/// elements take all of their outer node's force).
inline void element_total_forces(const PlaneContactArrays& a) {
  const int n = a.ne;
  for (int c = 0; c < 3; ++c) {
    const double* __restrict fi = a.F_int + c * (n + 1);
    const double* __restrict fe = a.F_ext + c * (n + 1);
    double* __restrict o = a.f_elem + c * n;
    for (int k = 0; k < n; ++k) o[k] = 0.0 + 0.5 * ((fi[k] + fe[k]) + (fi[k + 1] + fe[k + 1]));
    o[0] += 0.5 * (fi[0] + fe[0]);
    o[n - 1] += 0.5 * (fi[n] + fe[n]);
  }
}

/// F_ext += the element forces f (rod layout), half to each node of the element, in
/// _elements_to_nodes_inplace's order: node j takes f_{j−1}/2, then f_j/2.
inline void elements_to_nodes(const PlaneContactArrays& a, const double* f) {
  const int n = a.ne;
  for (int c = 0; c < 3; ++c) {
    double* __restrict out = a.F_ext + c * (n + 1);
    const double* __restrict h = f + c * n;
    const double first = out[0] + 0.5 * h[0], last = out[n] + 0.5 * h[n - 1];
    for (int j = 1; j < n; ++j) out[j] = (out[j] + 0.5 * h[j - 1]) + 0.5 * h[j];
    out[0] = first;
    out[n] = last;
  }
}

// ---- Anisotropic friction, per element (elastica/_contact_functions.py
// _calculate_contact_forces_rod_plane_with_anisotropic_friction, 1.0.0). Each formula is a
// template over the lane type (contact_lanes.hpp): four (AVX2 unit) or two elements per
// instruction, the last one of an odd count alone, with the same operations in the same order.

/// f(T, k) over the elements: blocks of W elements k, …, k + W − 1 with T = Wide (Lane2, or
/// Lane4 in the AVX2 unit), then pairs with T = Lane2, then the odd last element with
/// T = double. Every lane width gives an element the same bits (contact_lanes.hpp).
template <class Wide = lanes::Lane2, class F>
void for_elements(int n, F f) {
  int k = 0;
  for (; k + lanes::Lanes<Wide>::W <= n; k += lanes::Lanes<Wide>::W) f(Wide{}, k);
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
SOFTKOOP_CONTACT_INLINE T dot3(const Vec3T<T>& a, const Vec3T<T>& b) {
  T s = lanes::Lanes<T>::splat(0.0);
  s += a[0] * b[0];
  s += a[1] * b[1];
  s += a[2] * b[2];
  return s;
}
template <class T>
SOFTKOOP_CONTACT_INLINE T norm3(T a0, T a1, T a2) {
  return lanes::Lanes<T>::sqrt(a0 * a0 + a1 * a1 + a2 * a2);
}
template <class T>
SOFTKOOP_CONTACT_INLINE Vec3T<T> cross3(const Vec3T<T>& a, const Vec3T<T>& b) {
  return {{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}};
}
/// Q_k·v (matvec's order).
template <class T>
SOFTKOOP_CONTACT_INLINE Vec3T<T> director_times(const PlaneContactArrays& a, int k,
                                                const Vec3T<T>& v) {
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
SOFTKOOP_CONTACT_INLINE Vec3T<T> director_transpose_times(const PlaneContactArrays& a, int k,
                                                          const Vec3T<T>& v) {
  using L = lanes::Lanes<T>;
  Vec3T<T> o;
  for (int j = 0; j < 3; ++j)
    o.x[j] = L::load(a.Q + j * a.ne, 1, k) * v[0] + L::load(a.Q + (3 + j) * a.ne, 1, k) * v[1] +
             L::load(a.Q + (6 + j) * a.ne, 1, k) * v[2];
  return o;
}
/// Element k of a rod-layout field (structure of arrays: one row of ne per component).
template <class T>
SOFTKOOP_CONTACT_INLINE Vec3T<T> soa(const double* p, int ne, int k) {
  using L = lanes::Lanes<T>;
  return {{L::load(p, 1, k), L::load(p + ne, 1, k), L::load(p + 2 * ne, 1, k)}};
}
/// The contact point's arm −r n̂.
template <class T>
SOFTKOOP_CONTACT_INLINE Vec3T<T> arm(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const T rk = L::load(a.radius, 1, k);
  return {{-a.nh[0] * rk, -a.nh[1] * rk, -a.nh[2] * rk}};
}
/// contact_utils._find_slipping_elements: 1 below the threshold, then a ramp to 0 between one
/// and two thresholds. `far` is a bound on |v|² above which every rounding of the formula gives
/// +0 (slip_far_bound); when all lanes are beyond it the square root and the division are
/// skipped, with the same bits.
template <class T>
SOFTKOOP_CONTACT_INLINE T slip_function(const Vec3T<T>& v, double tol, double far) {
  using L = lanes::Lanes<T>;
  const T one = L::splat(1.0);
  const T ss = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];  // norm3's sum
  if (L::all(ss > far)) return L::splat(0.0);
  const T s = L::abs(L::sqrt(ss));
  const T ramp = L::abs(one - lanes::min(one, s / tol - 1.0));
  return L::select(s > tol, ramp, one);
}
/// The |v|² above which slip_function is +0 for the threshold tol: (2 tol)² with a relative
/// margin of 1e-6 (far above the few roundings between |v|² and s/tol − 1, so that s/tol − 1
/// rounds to >= 1 and the ramp to |1 − 1| = +0). Infinite (the shortcut never taken) when tol
/// is so small or large that its square would leave the normal range.
inline double slip_far_bound(double tol) {
  if (!(tol >= 1e-100 && tol <= 1e100)) return HUGE_VAL;
  return 4.0 * tol * tol * (1.0 + 1e-6);
}
/// T_ext,k += Q_k (arm × f).
template <class T>
SOFTKOOP_CONTACT_INLINE void add_arm_torque(const PlaneContactArrays& a, int k, const Vec3T<T>& f) {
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
SOFTKOOP_CONTACT_INLINE void normal_response(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> nh{{L::splat(a.nh[0]), L::splat(a.nh[1]), L::splat(a.nh[2])}};
  const T zero = L::splat(0.0);
  const T fn = dot3(nh, soa<T>(a.f_elem, a.ne, k));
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
    L::store(a.v_elem + i * a.ne, 1, k, v[i]);
  }
  const T gap = dot3(nh, x) - L::load(a.radius, 1, k);
  const T penetration = lanes::min(gap, zero);
  const T vn = dot3(nh, v);
  const auto on = !(gap > a.surface_tol);
  L::store_flag(a.contact, k, on);
  for (int i = 0; i < 3; ++i) {
    const T elastic = -a.k * (nh[i] * penetration);
    const T damping = -a.nu * (nh[i] * vn);
    L::store(a.f_normal + i * a.ne, 1, k, L::select(on, response[i] + elastic + damping, zero));
  }
  L::store(a.N, 1, k, L::select(on, norm3(response[0], response[1], response[2]), zero));
}

template <class T>
SOFTKOOP_CONTACT_INLINE void kinetic_friction(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> nh{{L::splat(a.nh[0]), L::splat(a.nh[1]), L::splat(a.nh[2])}};
  const T zero = L::splat(0.0);
  // In-plane axial direction: the tangent minus its normal part, normalised (+1e-14).
  const Vec3T<T> tg = soa<T>(a.tangents, a.ne, k);
  const T tn = dot3(nh, tg);
  const Vec3T<T> tp{{tg[0] - nh[0] * tn, tg[1] - nh[1] * tn, tg[2] - nh[2] * tn}};
  const T inv = 1.0 / (norm3(tp[0], tp[1], tp[2]) + 1e-14);
  const Vec3T<T> ax{{inv * tp[0], inv * tp[1], inv * tp[2]}};
  const Vec3T<T> v = soa<T>(a.v_elem, a.ne, k);
  const T va = dot3(v, ax);
  const T s = lanes::sign(va);
  const T kmu = 0.5 * (a.kf * (1 + s) + a.kb * (1 - s));
  const Vec3T<T> v_axial{{va * ax[0], va * ax[1], va * ax[2]}};
  const T slip_a = slip_function(v_axial, a.tol, a.slip_far);
  // Rolling direction.
  const Vec3T<T> roll{{ax[1] * nh[2] - ax[2] * nh[1], ax[2] * nh[0] - ax[0] * nh[2],
                       ax[0] * nh[1] - ax[1] * nh[0]}};
  // Slip velocity of the contact point along the rolling direction.
  const Vec3T<T> w = soa<T>(a.omega, a.ne, k);
  const Vec3T<T> rot =
      director_transpose_times(a, k, cross3(w, director_times(a, k, arm<T>(a, k))));
  const T vr = dot3(v, roll) + dot3(rot, roll);
  const Vec3T<T> v_roll{{vr * roll[0], vr * roll[1], vr * roll[2]}};
  const T slip_r = slip_function(v_roll, a.tol, a.slip_far);
  // Unit total slip velocity: shares the normal load between the two directions.
  Vec3T<T> u{{v_roll[0] + v_axial[0], v_roll[1] + v_axial[1], v_roll[2] + v_axial[2]}};
  const T un = norm3(u[0] + 1e-14, u[1] + 1e-14, u[2] + 1e-14);
  for (int i = 0; i < 3; ++i) u.x[i] = u[i] / un;
  const T N = L::load(a.N, 1, k);
  const T ua = dot3(u, ax), ur = dot3(u, roll);
  const auto on = L::flag(a.contact, k);
  Vec3T<T> f_roll;
  for (int i = 0; i < 3; ++i) {
    L::store(a.axial + i * a.ne, 1, k, ax[i]);
    L::store(a.rolling + i * a.ne, 1, k, roll[i]);
    L::store(a.f_stage + i * a.ne, 1, k,
             L::select(on, -((1.0 - slip_a) * kmu * N * ua * ax[i]), zero));
    f_roll.x[i] = L::select(on, -((1.0 - slip_r) * a.ks * N * ur * roll[i]), zero);
    L::store(a.f_rolling + i * a.ne, 1, k, f_roll[i]);
  }
  L::store(a.slip_axial, 1, k, slip_a);
  L::store(a.slip_rolling, 1, k, slip_r);
  add_arm_torque(a, k, f_roll);
}

template <class T>
SOFTKOOP_CONTACT_INLINE void static_axial_friction(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  const Vec3T<T> ax = soa<T>(a.axial, a.ne, k);
  const T fa = dot3(soa<T>(a.f_elem, a.ne, k), ax);
  const T s = lanes::sign(fa);
  const T smu = 0.5 * (a.sf * (1 + s) + a.sb * (1 - s));
  const T fmax = L::load(a.slip_axial, 1, k) * smu * L::load(a.N, 1, k);
  const T mag = lanes::min(L::abs(fa), fmax);
  const auto on = L::flag(a.contact, k);
  for (int i = 0; i < 3; ++i)
    L::store(a.f_stage + i * a.ne, 1, k, L::select(on, -(mag * s * ax[i]), L::splat(0.0)));
}

template <class T>
SOFTKOOP_CONTACT_INLINE void static_rolling_friction(const PlaneContactArrays& a, int k) {
  using L = lanes::Lanes<T>;
  Vec3T<T> tau;
  for (int i = 0; i < 3; ++i)
    tau.x[i] = L::load(a.T_int + i * a.ne, 1, k) + L::load(a.T_ext + i * a.ne, 1, k);
  const T ta = dot3(director_transpose_times(a, k, tau), soa<T>(a.axial, a.ne, k));
  const Vec3T<T> roll = soa<T>(a.rolling, a.ne, k);
  const T fr = dot3(soa<T>(a.f_elem, a.ne, k), roll);
  const T rk = L::load(a.radius, 1, k);
  const T num = rk * fr - 2.0 * ta;
  const T fmax = L::load(a.slip_rolling, 1, k) * a.ss * L::load(a.N, 1, k);
  T mag;
  // A slipping element (fmax = ±0) whose no-slip force −num/3/r is surely nonzero (r in a
  // normal range, |num| far from underflow, not NaN): min(|noslip|, fmax) is fmax, and only
  // the sign of noslip, −sign(num), is needed. The two divisions are then skipped (same bits).
  if (L::all((fmax == 0.0) & (rk >= 1e-10) & (rk <= 1e10) & (L::abs(num) >= 1e-290))) {
    mag = fmax * L::select(num > 0.0, L::splat(-1.0), L::splat(1.0));
  } else {
    const T noslip = -(num / 3.0 / rk);
    mag = lanes::min(L::abs(noslip), fmax) * lanes::sign(noslip);
  }
  const auto on = L::flag(a.contact, k);
  Vec3T<T> f;
  for (int i = 0; i < 3; ++i) {
    f.x[i] = L::select(on, mag * roll[i], L::splat(0.0));
    L::store(a.f_rolling + i * a.ne, 1, k, f[i]);
  }
  // τ_ext was read above for this element: its own torque is added after (the order of
  // PyElastica's two whole-array passes, element by element).
  add_arm_torque(a, k, f);
}

/// The fused passes (PlaneContactPasses): each element's formulas in the order of the separate
/// whole-array passes; no formula reads what a later one of the same element writes.
template <class T>
SOFTKOOP_CONTACT_INLINE void normal_and_kinetic_friction(const PlaneContactArrays& a, int k) {
  normal_response<T>(a, k);
  kinetic_friction<T>(a, k);
}
template <class T>
SOFTKOOP_CONTACT_INLINE void static_friction(const PlaneContactArrays& a, int k) {
  static_axial_friction<T>(a, k);
  static_rolling_friction<T>(a, k);
}

#undef SOFTKOOP_CONTACT_INLINE

}  // namespace
}  // namespace softkoop::rod
