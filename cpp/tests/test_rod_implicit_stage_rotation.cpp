// The implicit stepper's stage rotation (softkoop/rod/implicit_stage_rotation.hpp) against the
// explicit engine's per-element Rodrigues update, over the angles the stages reach: the small
// ones of the explicit series, the polynomials' range up to θ = 1, the closed form beyond it.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "softkoop/detail/rod_rotation_kernels.hpp"
#include "softkoop/rod/implicit_stage_rotation.hpp"

using namespace softkoop::rod;

namespace {

// ne elements with angles θ_k = scale·|ω_k| spread over [0, theta_max]: random unit-ish
// directors (a rotation of the identity) and random axes.
struct Case {
  std::vector<double> q0, w;
  int ne;
};

Case make_case(int ne, double scale, double theta_max, unsigned seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> nd;
  std::uniform_real_distribution<double> ud(0.0, 1.0);
  Case c{std::vector<double>(9 * ne), std::vector<double>(3 * ne), ne};
  for (int k = 0; k < ne; ++k) {
    double q[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const double a[3] = {nd(gen), nd(gen), nd(gen)};
    rotate_in_place(q, 1.0, a);
    for (int j = 0; j < 9; ++j) c.q0[j * ne + k] = q[j];
    double axis[3] = {nd(gen), nd(gen), nd(gen)};
    const double n = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    const double theta = theta_max * (k == 0 ? 0.0 : ud(gen));
    for (int i = 0; i < 3; ++i) c.w[i * ne + k] = axis[i] / n * theta / scale;
  }
  return c;
}

// largest |entry difference| between rotate_stage and rotate_in_place over all elements
double worst_difference(const Case& c, double scale) {
  std::vector<double> q(9 * c.ne), scratch(2 * c.ne);
  rotate_stage(c.q0.data(), c.w.data(), c.ne, scale, q.data(), scratch.data());
  double worst = 0.0;
  for (int k = 0; k < c.ne; ++k) {
    double ref[9];
    for (int j = 0; j < 9; ++j) ref[j] = c.q0[j * c.ne + k];
    const double w[3] = {c.w[k], c.w[c.ne + k], c.w[2 * c.ne + k]};
    rotate_in_place(ref, scale, w);
    for (int j = 0; j < 9; ++j) worst = std::max(worst, std::abs(q[j * c.ne + k] - ref[j]));
  }
  return worst;
}

}  // namespace

TEST(ImplicitStageRotation, MatchesTheExplicitRotationAtEveryAngle) {
  const double scale = 5e-4;
  // θ up to 0.005 (explicit series), 0.3 and 0.99 (polynomials), 3 (some closed form)
  for (double theta_max : {0.005, 0.3, 0.99, 3.0}) {
    for (int ne : {1, 7, 20, 33}) {
      const Case c = make_case(ne, scale, theta_max, 11u + ne);
      // a few ulps of entries of size 1: the closed form beyond θ = 1 divides by |ω| where
      // rotate_in_place normalises the axis first
      EXPECT_LT(worst_difference(c, scale), 1e-15)
          << "theta_max " << theta_max << ", ne " << ne;
    }
  }
}

// largest |Q·Qᵀ − I| entry over the elements of a structure-of-arrays director field
double orthonormality_error(const std::vector<double>& q, int ne) {
  double worst = 0.0;
  for (int k = 0; k < ne; ++k)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        double dot = 0.0;
        for (int j = 0; j < 3; ++j) dot += q[(3 * a + j) * ne + k] * q[(3 * b + j) * ne + k];
        worst = std::max(worst, std::abs(dot - (a == b ? 1.0 : 0.0)));
      }
  return worst;
}

TEST(ImplicitStageRotation, KeepsTheDirectorsOrthonormal) {
  // from identity directors (exactly orthonormal), so that the error is R's own
  const double scale = 1e-3;
  Case c = make_case(40, scale, 0.999, 3u);
  for (int k = 0; k < c.ne; ++k)
    for (int j = 0; j < 9; ++j) c.q0[j * c.ne + k] = j % 4 == 0 ? 1.0 : 0.0;
  std::vector<double> q(9 * c.ne), scratch(2 * c.ne);
  rotate_stage(c.q0.data(), c.w.data(), c.ne, scale, q.data(), scratch.data());
  EXPECT_LT(orthonormality_error(q, c.ne), 1e-15);
}

TEST(ImplicitStageRotation, ANonFiniteRateGivesNonFiniteDirectors) {
  const double scale = 1e-3;
  Case c = make_case(9, scale, 0.2, 5u);
  c.w[4] = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> q(9 * c.ne), scratch(2 * c.ne);
  rotate_stage(c.q0.data(), c.w.data(), c.ne, scale, q.data(), scratch.data());
  EXPECT_TRUE(std::isnan(q[4])) << "element 4's directors must carry the NaN";
  EXPECT_TRUE(std::isfinite(q[3])) << "the other elements are unaffected";
}
