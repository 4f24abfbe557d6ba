// The mid-range θ/sin θ series of series.hpp (used by the scalar inverse rotation and the
// vector Voronoi kernels for 1e-3 <= 1 − cos θ < 0.1) against 80-bit long double arithmetic.
// Its header promises 1 ulp; a wrong coefficient, a dropped order or a misordered Estrin tail
// shows here as an error far above that.
#include <gtest/gtest.h>

#include <cmath>

#include "softkoop/rod/series.hpp"

namespace {

// θ/sin θ with z = sin²(θ/2): θ = 2 asin(√z), sin θ = 2 √z √(1 − z).
long double reference(long double z) {
  const long double s = std::sqrt(z);
  return std::asin(s) / (s * std::sqrt(1.0L - z));
}

TEST(RodSeries, ThetaOverSinIsWithinOneUlpOverItsRange) {
  // u = 1 − cos θ in [1e-3, 0.1) ⇒ z = u/2 in [5e-4, 0.05).
  const int n = 200000;
  double worst = 0.0, worst_z = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double z = 5e-4 + (0.05 - 5e-4) * (static_cast<double>(i) / n);
    const long double ref = reference(z);
    const double got = softkoop::rod::series::theta_over_sin_mid(z);
    const double rel = static_cast<double>(std::fabs((static_cast<long double>(got) - ref) / ref));
    if (rel > worst) {
      worst = rel;
      worst_z = z;
    }
  }
  // The result lies in [1, 1.034): one ulp there is 2.2e-16 relative; allow the rounding of the
  // reference itself (~1e-19) on top.
  EXPECT_LE(worst, 2.23e-16) << "at z = " << worst_z;
}

TEST(RodSeries, VectorTypeGivesTheScalarResultPerLane) {
  typedef double v2 __attribute__((vector_size(16)));  // SSE2: no ABI change
  const v2 z = {5e-4, 0.0499};
  const v2 r = softkoop::rod::series::theta_over_sin_mid(z);
  for (int k = 0; k < 2; ++k) EXPECT_EQ(r[k], softkoop::rod::series::theta_over_sin_mid(z[k])) << k;
}

}  // namespace
