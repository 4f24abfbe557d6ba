#pragma once
// Power series shared by the scalar reference path (rod_rotation_kernels.hpp) and the vector kernels
// (cpp/src/rod/rod_kernels_impl.hpp). One definition, so both paths perform the same IEEE
// operations in the same order and stay bit-identical. Plain arithmetic on T (double, or a GCC
// vector of doubles): no library calls and nothing from Eigen or the standard library, so the
// per-ISA units may include it (see rod_kernels_avx2.cpp).

namespace softkoop::rod::series {
namespace {

/// θ/sin θ for 1e-3 <= u < 0.1, where u = 1 − cos θ and z = u/2 = sin²(θ/2):
/// asin(√z)/(√z·√(1 − z)) = Σ_{n=0}^{13} a_n zⁿ, a_n = 4ⁿ(n!)²/(2n+1)! (truncation < 3e-19
/// relative). The low orders are a Horner chain (they carry the accuracy) and the high orders,
/// damped by z⁴ < 7e-6, Estrin's scheme: the latency is ~a third of the 14-step Horner chain,
/// which bounded the Voronoi sweep of bent rods. ≤ 2.2e-16 relative (1 ulp) against 40-digit
/// arithmetic over the whole range (cpp/tests/test_rod_series.cpp).
template <class T>
inline T theta_over_sin_mid(T z) {
  const T z2 = z * z;
  const T z4 = z2 * z2;
  const T z8 = z4 * z4;
  const T low = 1.0 + z * (2.0 / 3.0 + z * (8.0 / 15.0 + z * (16.0 / 35.0)));
  const T p0 = 128.0 / 315.0 + z * (256.0 / 693.0);
  const T p1 = 1024.0 / 3003.0 + z * (2048.0 / 6435.0);
  const T p2 = 32768.0 / 109395.0 + z * (65536.0 / 230945.0);
  const T p3 = 262144.0 / 969969.0 + z * (524288.0 / 2028117.0);
  const T p4 = 4194304.0 / 16900975.0 + z * (8388608.0 / 35102025.0);
  const T high = (p0 + z2 * p1) + z4 * (p2 + z2 * p3) + z8 * p4;
  return low + z4 * high;
}

/// exp(y) for |y| < 0.02: Taylor polynomial of degree 7 (truncation y⁸/8! < 6.4e-19 relative).
/// The damper's c^e = c·exp((e − 1) log c) (damper.cpp pow_near_one): strains |e − 1| < 0.2 at
/// |log c| ≤ 0.1 fall here. 1 + r with r = y + … < 0.021 by Estrin's scheme: the error of r
/// is far below an ulp of the result, the final add rounds once (≤ 1 ulp, test_rod_series.cpp),
/// and the dependency chain is about a third of Horner's, which bounded the damped ω kick.
template <class T>
inline T exp_small(T y) {
  const T y2 = y * y;
  const T y4 = y2 * y2;
  const T lo = y + y2 * (0.5 + y * (1.0 / 6.0));
  const T hi = (1.0 / 24.0 + y * (1.0 / 120.0)) + y2 * (1.0 / 720.0 + y * (1.0 / 5040.0));
  return 1.0 + (lo + y4 * hi);
}

/// exp(y) for |y| < 0.1: degree 10 (truncation < 3e-19 relative), Horner.
template <class T>
inline T exp_mid(T y) {
  return 1.0 +
         y * (1.0 +
              y * (0.5 +
                   y * (1.0 / 6.0 +
                        y * (1.0 / 24.0 +
                             y * (1.0 / 120.0 +
                                  y * (1.0 / 720.0 +
                                       y * (1.0 / 5040.0 + y * (1.0 / 40320.0 +
                                                                y * (1.0 / 362880.0 +
                                                                     y * (1.0 / 3628800.0))))))))));
}

/// c^e beyond exp_mid's range (0.1 <= |y| < kExpWideLimit, y = (e − 1) log c): a stretched or
/// compressed rod with strong rotational damping (log c ≈ −1 for γ dt · 4/r² ≈ 1) has |y| there
/// on most elements, where std::pow per element costs more than the rest of the kick. Cody–Waite
/// reduction y = m ln 2 + r, |r| <= ln 2 / 2, then exp(r) (exp_reduced) and an exact scaling
/// by 2^m, which the caller forms (std::ldexp in the scalar path, blends in the vector kernels).
constexpr double kExpWideLimit = 4.5;  // |m| <= 7 below it
constexpr double kInvLn2 = 1.44269504088896338700e+00;
constexpr double kLn2Hi = 6.93147180369123816490e-01;  // 32 trailing zero bits: m·kLn2Hi is exact
constexpr double kLn2Lo = 1.90821492927058770002e-10;

/// The integer nearest to x (ties to even) for |x| < 2^51, as a double: adding and subtracting
/// 1.5·2^52 rounds away the fraction in the default rounding mode (no library call, so the
/// vector kernels and the scalar path compute the same m).
template <class T>
inline T round_to_integer(T x) {
  return (x + 6755399441055744.0) - 6755399441055744.0;
}

/// The reduced argument of exp_wide: r = y − m ln 2 with m = round_to_integer(y / ln 2).
template <class T>
inline T exp_wide_reduce(T y, T m) {
  return (y - m * kLn2Hi) - m * kLn2Lo;
}

/// exp(r) for |r| <= 0.35 (ln 2 / 2 plus the reduction's round-off): Taylor polynomial of
/// degree 13 (truncation r¹⁴/14! < 5e-18 relative) as 1 + q, q by Estrin's scheme in r⁴: the
/// high orders carry r⁴ <= 0.015, so their round-off is far below an ulp of the result, and
/// the dependency chain is about a quarter of Horner's (the damped ω kick of a stretched,
/// strongly damped rod evaluates this for every element). With the 2^m scaling ≤ 2 ulp over
/// |y| < kExpWideLimit against 80-bit arithmetic (test_rod_series.cpp).
template <class T>
inline T exp_reduced(T r) {
  const T r2 = r * r;
  const T r4 = r2 * r2;
  const T a = r + r2 * (0.5 + r * (1.0 / 6.0));
  const T b = (1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0 + r * (1.0 / 5040.0));
  const T c =
      (1.0 / 40320.0 + r * (1.0 / 362880.0)) + r2 * (1.0 / 3628800.0 + r * (1.0 / 39916800.0));
  const T d = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0);
  return 1.0 + (a + r4 * (b + r4 * (c + r4 * d)));
}

}  // namespace
}  // namespace softkoop::rod::series
