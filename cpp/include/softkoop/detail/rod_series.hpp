#pragma once
// Power series shared by the scalar reference path (rod_rotation_kernels.hpp) and the vector kernels
// (cpp/src/rod/rod_kernels_impl.hpp). One definition, so both paths perform the same IEEE
// operations in the same order and stay bit-identical. Plain arithmetic on T (double, or a GCC
// vector of doubles) and fused multiply-adds (fmadd): nothing from Eigen or the standard library,
// so the per-ISA units may include it (see rod_kernels_avx2.cpp).

namespace softkoop::rod::series {
namespace {

/// a·b + c with a single rounding (IEEE fused multiply-add). The rod kernels fuse the same
/// products in the scalar reference path and in every vector build, so the paths stay
/// bit-identical while each fused pair costs one operation (and one latency) instead of two.
/// The vector builds declare their lane-type overloads (same name, a vector type for a, and a
/// vector or a double for b and c) before including this header (rod_kernels_avx2.cpp); a
/// double is fused by the hardware instruction where the unit targets FMA, by the C library's
/// fma otherwise (same result, correctly rounded either way).
inline double fmadd(double a, double b, double c) { return __builtin_fma(a, b, c); }

}  // namespace

/// On a function of the scalar path that fuses through fmadd: on x86-64 Linux builds without FMA
/// in their baseline, a second copy compiled for FMA is selected at load time (ifunc) on CPUs that
/// have it, where each fmadd is one instruction instead of a call to the C library's fma (same
/// result). Such a unit disables implicit contraction (`#pragma GCC optimize("fp-contract=off")`):
/// in the FMA copy GCC would otherwise fuse other products too, unlike the vector kernels.
#if defined(__x86_64__) && defined(__linux__) && !defined(__FMA__) && defined(__GNUC__) && \
    !defined(__clang__)
#define SOFTKOOP_SCALAR_FMA_CLONES __attribute__((target_clones("fma", "default")))
#else
#define SOFTKOOP_SCALAR_FMA_CLONES
#endif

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
  const T low = fmadd(z, fmadd(z, fmadd(z, 16.0 / 35.0, 8.0 / 15.0), 2.0 / 3.0), 1.0);
  const T p0 = fmadd(z, 256.0 / 693.0, 128.0 / 315.0);
  const T p1 = fmadd(z, 2048.0 / 6435.0, 1024.0 / 3003.0);
  const T p2 = fmadd(z, 65536.0 / 230945.0, 32768.0 / 109395.0);
  const T p3 = fmadd(z, 524288.0 / 2028117.0, 262144.0 / 969969.0);
  const T p4 = fmadd(z, 8388608.0 / 35102025.0, 4194304.0 / 16900975.0);
  const T high = fmadd(z8, p4, fmadd(z4, fmadd(z2, p3, p2), fmadd(z2, p1, p0)));
  return fmadd(z4, high, low);
}

/// θ/sin θ for u < 1e-3 (θ < 0.045, nearly straight rods), z = u/2: the shorter form S(z)·P(z)
/// with S(z) = acos(1−u)/sqrt(u(2−u))·sqrt(1−z) = Σ c_n zⁿ, c_n = (2n)!/(4ⁿ(n!)²(2n+1)) and
/// P(z) = 1/sqrt(1 − z) = Σ binom(2n, n)(z/4)ⁿ, two short independent Horner chains
/// (truncation < 1e-18).
template <class T>
inline T theta_over_sin_short(T z) {
  const T S = fmadd(
      z,
      fmadd(z, fmadd(z, fmadd(z, fmadd(z, 63.0 / 2816.0, 35.0 / 1152.0), 5.0 / 112.0), 3.0 / 40.0),
            1.0 / 6.0),
      1.0);
  const T P = fmadd(
      z,
      fmadd(z, fmadd(z, fmadd(z, fmadd(z, 63.0 / 256.0, 35.0 / 128.0), 5.0 / 16.0), 3.0 / 8.0),
            0.5),
      1.0);
  return S * P;
}

/// sin θ/θ and (1 − cos θ)/θ² as series in t = θ² for t < 1e-4 (the small-angle Rodrigues
/// rotation, rod_rotation_kernels.hpp rotate_in_place; truncation < 3e-22), times `scale` and
/// `scale2` = scale² respectively.
template <class T>
inline void rotation_series(T t, double scale, double scale2, T& sinc, T& cosc) {
  sinc = scale * fmadd(t, fmadd(t, fmadd(t, -1.0 / 5040.0, 1.0 / 120.0), -1.0 / 6.0), 1.0);
  cosc = scale2 * fmadd(t, fmadd(t, fmadd(t, -1.0 / 40320.0, 1.0 / 720.0), -1.0 / 24.0), 0.5);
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
  const T lo = fmadd(y2, fmadd(y, 1.0 / 6.0, 0.5), y);
  const T hi = fmadd(y2, fmadd(y, 1.0 / 5040.0, 1.0 / 720.0), fmadd(y, 1.0 / 120.0, 1.0 / 24.0));
  return 1.0 + fmadd(y4, hi, lo);
}

/// exp(y) for |y| < 0.1: degree 10 (truncation < 3e-19 relative), Horner.
template <class T>
inline T exp_mid(T y) {
  constexpr double inv_fact[11] = {
      1.0,         1.0,          0.5,           1.0 / 6.0,      1.0 / 24.0,     1.0 / 120.0,
      1.0 / 720.0, 1.0 / 5040.0, 1.0 / 40320.0, 1.0 / 362880.0, 1.0 / 3628800.0};
  T p = fmadd(y, inv_fact[10], inv_fact[9]);
  for (int n = 8; n >= 0; --n) p = fmadd(y, p, inv_fact[n]);
  return p;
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
  const T a = fmadd(r2, fmadd(r, 1.0 / 6.0, 0.5), r);
  const T b = fmadd(r2, fmadd(r, 1.0 / 5040.0, 1.0 / 720.0), fmadd(r, 1.0 / 120.0, 1.0 / 24.0));
  const T c = fmadd(r2, fmadd(r, 1.0 / 39916800.0, 1.0 / 3628800.0),
                    fmadd(r, 1.0 / 362880.0, 1.0 / 40320.0));
  const T d = fmadd(r, 1.0 / 6227020800.0, 1.0 / 479001600.0);
  return 1.0 + fmadd(r4, fmadd(r4, fmadd(r4, d, c), b), a);
}

}  // namespace
}  // namespace softkoop::rod::series
