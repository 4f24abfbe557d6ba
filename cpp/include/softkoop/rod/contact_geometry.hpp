#pragma once
// Geometry shared by the rod contacts, in PyElastica 1.0.0's floating-point order
// (elastica/contact_utils.py): dot products from 0 in component order, a rod's grown bounding
// box and the shortest segment–segment and segment–point vectors.

#include <cmath>

#include "softkoop/rod/rod.hpp"

namespace softkoop::rod::contact {

/// Σ a_i b_i accumulated from 0 in component order (`_dot_product`).
inline double dot3(const Vec3& a, const Vec3& b) {
  double s = 0.0;
  for (int i = 0; i < 3; ++i) s += a[i] * b[i];
  return s;
}

inline double norm3(const Vec3& a) { return std::sqrt(dot3(a, a)); }

/// Column k of a 3 x N field.
inline Vec3 node(const Field3& x, int k) { return Vec3(x(0, k), x(1, k), x(2, k)); }

/// Edge l_k t_k of element k.
inline Vec3 element_edge(const Rod& r, int k) {
  return Vec3(r.lengths[k] * r.tangents(0, k), r.lengths[k] * r.tangents(1, k),
              r.lengths[k] * r.tangents(2, k));
}

/// Bounding box of a rod's nodes grown by max(radius) + max(length) on every side, or by
/// max(radius) only when `with_length` is false (`_prune_using_aabbs_rod_*`). Reads r.radius,
/// which the caller brings up to date (Rod::update_radius).
void rod_aabb(const Rod& r, double lo[3], double hi[3], bool with_length = true);

/// Shortest vector from segment (x1, x1 + e1) to segment (x2, x2 + e2), PyElastica's
/// `_find_min_dist` (its parallel test, clipping and end-point candidates). `s_out`, if given,
/// receives the parameter s of the closest point x2 + s·e2 on the second segment.
Vec3 segment_distance(const Vec3& x1, const Vec3& e1, const Vec3& x2, const Vec3& e2,
                      double* s_out = nullptr);

/// Shortest vector from segment (x1, x1 + e1) to the point x2 (`_find_min_dist_cylinder_sphere`).
Vec3 point_distance(const Vec3& x1, const Vec3& e1, const Vec3& x2);

}  // namespace softkoop::rod::contact
