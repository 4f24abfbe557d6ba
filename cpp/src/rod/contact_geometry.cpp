// Contact geometry in PyElastica 1.0.0's floating-point order (elastica/contact_utils.py).
#include "softkoop/rod/contact_geometry.hpp"

#include <algorithm>
#include <cmath>

namespace softkoop::rod::contact {
namespace {

double clip(double x, double lo, double hi) { return std::max(lo, std::min(x, hi)); }

bool out_of_bounds(double x, double lo, double hi) { return x < lo || x > hi; }

}  // namespace

void rod_aabb(const Rod& r, double lo[3], double hi[3], bool with_length) {
  double max_radius = r.radius[0], max_length = r.lengths[0];
  for (int k = 1; k < r.n_elems; ++k) {
    max_radius = std::max(max_radius, r.radius[k]);
    max_length = std::max(max_length, r.lengths[k]);
  }
  const double grow = with_length ? max_radius + max_length : max_radius;
  for (int i = 0; i < 3; ++i) {
    double mn = r.position(i, 0), mx = r.position(i, 0);
    for (int k = 1; k < r.n_nodes(); ++k) {
      mn = std::min(mn, r.position(i, k));
      mx = std::max(mx, r.position(i, k));
    }
    lo[i] = mn - grow;
    hi[i] = mx + grow;
  }
}

Vec3 segment_distance(const Vec3& x1, const Vec3& e1, const Vec3& x2, const Vec3& e2,
                      double* s_out) {
  const double e1e1 = dot3(e1, e1), e1e2 = dot3(e1, e2), e2e2 = dot3(e2, e2);
  const double x1e1 = dot3(x1, e1), x1e2 = dot3(x1, e2), x2e1 = dot3(e1, x2), x2e2 = dot3(x2, e2);
  double s = 0.0, t = 0.0;
  const bool parallel = std::fabs(1.0 - e1e2 * e1e2 / (e1e1 * e2e2)) < 1e-6;
  if (parallel) {
    t = clip((x2e1 - x1e1) / e1e1, 0.0, 1.0);
    s = clip((x1e2 + t * e1e2 - x2e2) / e2e2, 0.0, 1.0);
  } else {
    s = (e1e1 * (x1e2 - x2e2) + e1e2 * (x2e1 - x1e1)) / (e1e1 * e2e2 - e1e2 * e1e2);
    t = (e1e2 * s + x2e1 - x1e1) / e1e1;
    if (out_of_bounds(s, 0.0, 1.0) || out_of_bounds(t, 0.0, 1.0)) {
      s = 0.0;
      t = clip((x2e1 - x1e1) / e1e1, 0.0, 1.0);
      double best = norm3(x1 + e1 * t - x2);
      double pt = clip((x2e1 + e1e2 - x1e1) / e1e1, 0.0, 1.0);
      double d = norm3(x1 + e1 * pt - x2 - e2);
      if (d < best) {
        s = 1.0;
        t = pt;
        best = d;
      }
      double ps = clip((x1e2 - x2e2) / e2e2, 0.0, 1.0);
      d = norm3(x2 + ps * e2 - x1);
      if (d < best) {
        s = ps;
        t = 0.0;
        best = d;
      }
      ps = clip((x1e2 + e1e2 - x2e2) / e2e2, 0.0, 1.0);
      d = norm3(x2 + ps * e2 - x1 - e1);
      if (d < best) {
        s = ps;
        t = 1.0;
      }
    }
  }
  if (s_out != nullptr) *s_out = s;
  return x2 + s * e2 - x1 - t * e1;
}

Vec3 point_distance(const Vec3& x1, const Vec3& e1, const Vec3& x2) {
  const double e1e1 = dot3(e1, e1), x1e1 = dot3(x1, e1), x2e1 = dot3(e1, x2);
  const double t = clip((x2e1 - x1e1) / e1e1, 0.0, 1.0);
  return x2 - x1 - t * e1;
}

}  // namespace softkoop::rod::contact
