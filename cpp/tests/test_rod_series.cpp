// The series of detail/rod_series.hpp against 80-bit long double arithmetic: the mid-range θ/sin θ (used by
// the scalar inverse rotation and the vector Voronoi kernels for 1e-3 <= 1 − cos θ < 0.1) and
// the two exp(y) polynomials of the damper's c^e. Their headers promise 1 ulp; a wrong
// coefficient, a dropped order or a misordered Estrin tail shows here as an error far above that.
#include <gtest/gtest.h>

#include <cmath>

// The series' fused multiply-adds for an SSE2 vector of two lanes, per lane (as the ISA units
// provide them for their vector types, rod_lane_fmadd.hpp), declared before the series header.
namespace test_lanes {
typedef double v2 __attribute__((vector_size(16)));  // SSE2: no ABI change
struct Sse2 {
  typedef v2 T;
  static T set1(double s) { return T{s, s}; }
  static T fma(T a, T b, T c) {
    return T{__builtin_fma(a[0], b[0], c[0]), __builtin_fma(a[1], b[1], c[1])};
  }
};
}  // namespace test_lanes
namespace softkoop::rod::series {
namespace {
using Lanes = test_lanes::Sse2;
}  // namespace
}  // namespace softkoop::rod::series
#include "../src/rod/rod_lane_fmadd.hpp"
#include "softkoop/detail/rod_series.hpp"

namespace {
using test_lanes::v2;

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
  const v2 z = {5e-4, 0.0499};
  const v2 r = softkoop::rod::series::theta_over_sin_mid(z);
  for (int k = 0; k < 2; ++k) EXPECT_EQ(r[k], softkoop::rod::series::theta_over_sin_mid(z[k])) << k;
}

// Worst error of f against expl over [-ymax, ymax], in ulps of the result.
template <class F>
double worst_exp_ulps(F f, double ymax, double* at) {
  const int n = 200000;
  double worst = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double y = -ymax + 2.0 * ymax * (static_cast<double>(i) / n);
    const double got = f(y);
    const long double ref = std::exp(static_cast<long double>(y));
    const double ulp = std::nextafter(got, 2.0) - got;
    const double err = static_cast<double>(std::fabs(static_cast<long double>(got) - ref)) / ulp;
    if (err > worst) {
      worst = err;
      *at = y;
    }
  }
  return worst;
}

TEST(RodSeries, ExpSmallIsWithinOneUlpOverItsRange) {
  double at = 0.0;
  // |y| < 0.02, endpoints included; the reference's own rounding (~1e-19) is far below an ulp.
  const double worst =
      worst_exp_ulps([](double y) { return softkoop::rod::series::exp_small(y); }, 0.02, &at);
  EXPECT_LE(worst, 1.0) << "at y = " << at;
}

TEST(RodSeries, ExpMidIsWithinOneUlpOverItsRange) {
  double at = 0.0;
  const double worst =
      worst_exp_ulps([](double y) { return softkoop::rod::series::exp_mid(y); }, 0.1, &at);
  EXPECT_LE(worst, 1.0) << "at y = " << at;
}

TEST(RodSeries, ExpVectorTypeGivesTheScalarResultPerLane) {
  typedef double v2 __attribute__((vector_size(16)));
  const v2 y = {-0.0199, 0.0731};
  const v2 a = softkoop::rod::series::exp_small(y), b = softkoop::rod::series::exp_mid(y);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(a[k], softkoop::rod::series::exp_small(y[k])) << k;
    EXPECT_EQ(b[k], softkoop::rod::series::exp_mid(y[k])) << k;
  }
}

// The damper's wide-range c^e branch as damper.cpp composes it: Cody–Waite reduction, the
// degree-13 polynomial, exact 2^m scaling.
double exp_wide(double y) {
  namespace s = softkoop::rod::series;
  const double m = s::round_to_integer(y * s::kInvLn2);
  return s::exp_reduced(s::exp_wide_reduce(y, m)) * std::ldexp(1.0, static_cast<int>(m));
}

TEST(RodSeries, ExpWideIsWithinTwoUlpsOverItsRange) {
  double at = 0.0;
  const double worst = worst_exp_ulps(exp_wide, softkoop::rod::series::kExpWideLimit, &at);
  EXPECT_LE(worst, 2.0) << "at y = " << at;
}

TEST(RodSeries, RoundToIntegerRoundsHalfToEven) {
  namespace s = softkoop::rod::series;
  for (double x : {-6.5, -2.5, -0.5, 0.49, 0.5, 1.5, 2.5, 6.5, 3.2, -3.7})
    EXPECT_EQ(s::round_to_integer(x), std::nearbyint(x)) << x;
}

}  // namespace
