#pragma once
// Two-lane arithmetic for the contact kernels: the per-element formulas are written once as
// templates over the lane type T, instantiated for `double` (one element, the remainder) and
// for `Lane2` (two consecutive elements in one SSE2 register, the x86-64 baseline), and in the
// AVX2 unit for `Lane4` (contact_plane_avx2.cpp).
//
// Exactness: each lane performs the IEEE operation of the scalar expression (+, −, ×, ÷, √ are
// correctly rounded per lane, min/abs/sign/select are exact), so both instantiations give the
// same bits for an element as long as the formulas keep their operation order; the caller's
// unit disables FP contraction so that no instantiation fuses a multiply-add.
#include <cmath>
#include <cstdint>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace softkoop::rod {
namespace {  // internal linkage: the AVX2 unit compiles its own copy (contact_plane_kernels.hpp)
namespace lanes {

typedef double Lane2 __attribute__((vector_size(16)));
typedef std::int64_t Mask2 __attribute__((vector_size(16)));

template <class T>
struct Lanes;

template <>
struct Lanes<double> {
  using Mask = bool;
  static constexpr int W = 1;
  static double splat(double c) { return c; }
  /// p[k·s] (the element k of a field whose consecutive elements are s doubles apart).
  static double load(const double* p, int s, int k) { return p[k * s]; }
  static void store(double* p, int s, int k, double a) { p[k * s] = a; }
  static Mask flag(const char* c, int k) { return c[k] != 0; }
  static void store_flag(char* c, int k, Mask m) { c[k] = m; }
  static double sqrt(double a) { return std::sqrt(a); }
  static double abs(double a) { return std::fabs(a); }
  static double select(Mask m, double a, double b) { return m ? a : b; }
  static bool all(Mask m) { return m; }
};

template <>
struct Lanes<Lane2> {
  using Mask = Mask2;
  static constexpr int W = 2;
  static Lane2 splat(double c) { return Lane2{c, c}; }
  static Lane2 load(const double* p, int s, int k) { return Lane2{p[k * s], p[(k + 1) * s]}; }
  static void store(double* p, int s, int k, Lane2 a) {
    p[k * s] = a[0];
    p[(k + 1) * s] = a[1];
  }
  static Mask flag(const char* c, int k) {
    return Mask{c[k] != 0 ? -1 : 0, c[k + 1] != 0 ? -1 : 0};
  }
  static void store_flag(char* c, int k, Mask m) {
    c[k] = m[0] != 0;
    c[k + 1] = m[1] != 0;
  }
  static Lane2 sqrt(Lane2 a) {
#if defined(__SSE2__)
    return (Lane2)_mm_sqrt_pd((__m128d)a);
#else
    return Lane2{std::sqrt(a[0]), std::sqrt(a[1])};
#endif
  }
  static Lane2 abs(Lane2 a) {  // clears the sign bit, as fabs
    return (Lane2)((Mask2)a & Mask2{INT64_MAX, INT64_MAX});
  }
  static Lane2 select(Mask m, Lane2 a, Lane2 b) { return m ? a : b; }
  static bool all(Mask m) { return m[0] != 0 && m[1] != 0; }
};

/// std::min(a, b) = b < a ? b : a (a NaN a or b gives a).
template <class T>
T min(T a, T b) {
  return Lanes<T>::select(b < a, b, a);
}

/// numpy's sign: −1, 0 or +1 (NaN stays NaN), without branches.
template <class T>
T sign(T x) {
  using L = Lanes<T>;
  const T one = L::splat(1.0), zero = L::splat(0.0);
  const T s = L::select(x > zero, one, zero) - L::select(x < zero, one, zero);
  return L::select(x == x, s, x);
}

}  // namespace lanes
}  // namespace
}  // namespace softkoop::rod
