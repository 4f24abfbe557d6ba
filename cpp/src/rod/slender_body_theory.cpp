// Float order follows elastica/interaction.py and elastica/contact_utils.py (1.0.0): the total
// length is a left-to-right sum, the element velocity is (m_{k+1} v_{k+1} + m_k v_k)/(m_k +
// m_{k+1}), and the tangent and radius are recomputed from the current lengths exactly as the
// rod's geometry update does (the engine's fast path does not store tangents).
#include "softkoop/rod/slender_body_theory.hpp"

#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

SlenderBodyTheory::SlenderBodyTheory(int rod, double dynamic_viscosity)
    : rod_(rod), mu_(dynamic_viscosity) {
  require(std::isfinite(dynamic_viscosity) && dynamic_viscosity >= 0,
          "dynamic_viscosity: must be finite and >= 0");
}

void SlenderBodyTheory::apply(std::vector<Rod>& rods, double) {
  constexpr double kPi = 3.14159265358979323846;
  Rod& r = rods[rod_];
  double total_length = 0.0;
  for (int k = 0; k < r.n_elems; ++k) total_length += r.lengths[k];
  for (int k = 0; k < r.n_elems; ++k) {
    const double l = r.lengths[k];
    const double m0 = r.mass[k], m1 = r.mass[k + 1];
    double t[3], v[3];
    for (int c = 0; c < 3; ++c) {
      t[c] = (r.position(c, k + 1) - r.position(c, k)) / l;
      v[c] = (m1 * r.velocity(c, k + 1) + m0 * r.velocity(c, k)) / (m1 + m0);
    }
    const double radius = std::sqrt(r.volume[k] / l / kPi);
    const double factor = -4.0 * kPi * mu_ / std::log(total_length / radius) * l;
    double f[3];
    for (int i = 0; i < 3; ++i) {
      double s = 0.0;
      for (int j = 0; j < 3; ++j) s += ((i == j ? 1.0 : 0.0) - 0.5 * (t[i] * t[j])) * v[j];
      f[i] = factor * s;
    }
    for (int c = 0; c < 3; ++c) {
      r.external_forces(c, k) += 0.5 * f[c];
      r.external_forces(c, k + 1) += 0.5 * f[c];
    }
  }
}

}  // namespace softkoop::rod
