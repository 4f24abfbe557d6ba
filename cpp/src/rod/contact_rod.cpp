// Rod–rod and rod self-contact. Every sum, product and branch follows elastica/contact_utils.py
// and elastica/_contact_functions.py (1.0.0): the pairs switch on distance thresholds, so a
// different rounding would change which pairs touch.
#include "softkoop/rod/contact_rod.hpp"

#include <algorithm>
#include <cmath>

#include "softkoop/common/checks.hpp"
#include "softkoop/rod/contact_geometry.hpp"

namespace softkoop::rod {
namespace {

using contact::dot3;
using contact::norm3;
using contact::segment_distance;

using contact::element_edge;
using contact::node;

/// The contact force of elements (i of rod a, j of rod b) along d̂, or false if they do not
/// touch. `equilibrium`: add the normal part of the elements' force difference (rod–rod only).
bool pair_force(const Rod& a, int i, const Rod& b, int j, double k, double nu, bool equilibrium,
                Vec3& force) {
  const double radii_sum = a.radius[i] + b.radius[j];
  const double length_sum = a.lengths[i] + b.lengths[j];
  const Vec3 xa = node(a.position, i), xb = node(b.position, j);
  if (norm3(xa - xb) >= radii_sum + length_sum) return false;
  Vec3 d = segment_distance(xa, element_edge(a, i), xb, element_edge(b, j));
  const double dlen = norm3(d);
  d /= dlen;
  const double gamma = radii_sum - dlen;
  if (gamma < -1e-5) return false;
  double normal_force = 0.0;
  if (equilibrium) {
    Vec3 eq;
    for (int c = 0; c < 3; ++c) {
      const double fa = 0.5 * (a.external_forces(c, i) + a.external_forces(c, i + 1) +
                               a.internal_forces(c, i) + a.internal_forces(c, i + 1));
      const double fb = 0.5 * (b.external_forces(c, j) + b.external_forces(c, j + 1) +
                               b.internal_forces(c, j) + b.internal_forces(c, j + 1));
      eq[c] = -fa + fb;
    }
    normal_force = std::fabs(std::min(dot3(eq, d), 0.0));
  }
  const double mask = gamma > 0.0 ? 1.0 : 0.0;
  const double contact_force = k * gamma;
  Vec3 v;
  for (int c = 0; c < 3; ++c)
    v[c] = 0.5 *
           ((a.velocity(c, i) + a.velocity(c, i + 1)) - (b.velocity(c, j) + b.velocity(c, j + 1)));
  const double damping = nu * dot3(v, d);
  const double mag = equilibrium ? normal_force + 0.5 * mask * (damping + contact_force)
                                 : 0.5 * mask * (damping + contact_force);
  force = mag * d;
  return true;
}

/// F[k] ∓= w0·f, F[k+1] ∓= w1·f with PyElastica's (f·2)/3 and (f·4)/3 end weights.
void add_to_nodes(Field3& F, int k, const Vec3& f, int weights, double sgn) {
  for (int c = 0; c < 3; ++c) {
    double w0 = f[c], w1 = f[c];
    if (weights == 1) {  // first element
      w0 = f[c] * 2 / 3;
      w1 = f[c] * 4 / 3;
    } else if (weights == 2) {  // last element
      w0 = f[c] * 4 / 3;
      w1 = f[c] * 2 / 3;
    }
    if (sgn > 0) {
      F(c, k) += w0;
      F(c, k + 1) += w1;
    } else {
      F(c, k) -= w0;
      F(c, k + 1) -= w1;
    }
  }
}

}  // namespace

void detail::FarPairBound::update(const Rod& r) {
  const int n = r.n_elems;
  if (static_cast<int>(reach.size()) != n) {
    mid_x.resize(n), mid_y.resize(n), mid_z.resize(n), reach.resize(n), edge_ok.resize(n);
  }
  for (int k = 0; k < n; ++k) {
    const Vec3 x = node(r.position, k), e = element_edge(r, k);
    mid_x[k] = x[0] + 0.5 * e[0];
    mid_y[k] = x[1] + 0.5 * e[1];
    mid_z[k] = x[2] + 0.5 * e[2];
    reach[k] = 1e-5 + 1e-9 + 0.5 * r.lengths[k] + r.radius[k];
    const double ee = dot3(e, e);
    edge_ok[k] = ee >= 1e-300 && ee <= 1e300;
  }
}

RodRodContact::RodRodContact(int rod_one, int rod_two, double k, double nu)
    : one_(rod_one), two_(rod_two), k_(k), nu_(nu) {
  require(rod_one != rod_two, "RodRodContact: the two rods must differ (use RodSelfContact)");
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
}

void RodRodContact::apply(std::vector<Rod>& rods, double) {
  Rod& a = rods[one_];
  Rod& b = rods[two_];
  a.update_radius();  // PyElastica's radius of this stage
  b.update_radius();
  double lo_a[3], hi_a[3], lo_b[3], hi_b[3];
  contact::rod_aabb(a, lo_a, hi_a);
  contact::rod_aabb(b, lo_b, hi_b);
  for (int c = 0; c < 3; ++c)
    if (hi_b[c] < lo_a[c] || lo_b[c] > hi_a[c]) return;
  const int na = a.n_elems, nb = b.n_elems;
  far_one_.update(a);
  far_two_.update(b);
  Vec3 f;
  for (int i = 0; i < na; ++i)
    for (int j = 0; j < nb; ++j) {
      if (far_one_.far(i, far_two_, j) || !pair_force(a, i, b, j, k_, nu_, true, f)) continue;
      add_to_nodes(a.external_forces, i, f, i == 0 ? 1 : (i == na - 1 ? 2 : 0), -1.0);
      add_to_nodes(b.external_forces, j, f, j == 0 ? 1 : (j == nb - 1 ? 2 : 0), +1.0);
    }
}

RodSelfContact::RodSelfContact(int rod, double k, double nu) : rod_(rod), k_(k), nu_(nu) {
  require(std::isfinite(k) && k >= 0.0, "k: the contact stiffness must be finite and >= 0");
  require(std::isfinite(nu) && nu >= 0.0, "nu: the contact damping must be finite and >= 0");
}

void RodSelfContact::apply(std::vector<Rod>& rods, double) {
  Rod& r = rods[rod_];
  r.update_radius();  // PyElastica's radius of this stage
  const int n = r.n_elems;
  far_.update(r);
  Vec3 f;
  for (int i = 0; i < n; ++i) {
    // Neighbours within about one radius along the rod never count as touching.
    const int skip =
        static_cast<int>(1 + std::ceil(0.8 * 3.14159265358979323846 * r.radius[i] / r.lengths[i]));
    for (int j = i - skip; j >= 0; --j) {
      if (far_.far(i, far_, j) || !pair_force(r, i, r, j, k_, nu_, false, f)) continue;
      add_to_nodes(r.external_forces, i, f, i == n - 1 ? 2 : 0, -1.0);
      add_to_nodes(r.external_forces, j, f, j == 0 ? 1 : 0, +1.0);
    }
  }
}

}  // namespace softkoop::rod
