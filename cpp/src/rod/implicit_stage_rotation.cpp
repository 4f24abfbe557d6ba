// The implicit stepper's stage rotation (implicit_stage_rotation.hpp).
#include "softkoop/rod/implicit_stage_rotation.hpp"

#include <cmath>

// A copy for AVX2 + FMA chosen at load time where the baseline has neither: the loops below are
// plain element-wise arithmetic, 4 lanes wide there instead of 2. The clone names the ISA level
// (x86-64-v3: AVX2, FMA, ...), which the load-time resolver tests by CPU features; a clone named
// by a CPU model (arch=haswell) is chosen on that model only, never on an AMD CPU.
#if defined(__x86_64__) && defined(__linux__) && !defined(__AVX2__) && defined(__GNUC__) && \
    !defined(__clang__)
#define SOFTKOOP_STAGE_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define SOFTKOOP_STAGE_CLONES
#endif

namespace softkoop::rod {

namespace {

// Taylor coefficients in t = θ² of sin θ/θ = Σ (−t)ⁿ/(2n+1)! and (1 − cos θ)/θ² = Σ (−t)ⁿ/(2n+2)!,
// n = 0..8: for t < 1 the first omitted terms are 1/19! ≈ 8e-18 and 1/20! ≈ 4e-19.
constexpr double kSinc[9] = {1.0,
                             -1.0 / 6.0,
                             1.0 / 120.0,
                             -1.0 / 5040.0,
                             1.0 / 362880.0,
                             -1.0 / 39916800.0,
                             1.0 / 6227020800.0,
                             -1.0 / 1307674368000.0,
                             1.0 / 355687428096000.0};
constexpr double kCosc[9] = {1.0 / 2.0,
                             -1.0 / 24.0,
                             1.0 / 720.0,
                             -1.0 / 40320.0,
                             1.0 / 3628800.0,
                             -1.0 / 479001600.0,
                             1.0 / 87178291200.0,
                             -1.0 / 20922789888000.0,
                             1.0 / 6402373705728000.0};
constexpr double kSeriesBound = 1.0;  // θ² below which the polynomials are used

}  // namespace

namespace {

// sin θ/|ω| = scale·(sin θ/θ) and (1 − cos θ)/|ω|² = scale²·(1 − cos θ)/θ² per element by the
// polynomials; returns the number of elements with θ² ≥ kSeriesBound or a non-finite ω.
// Separate functions with restrict arguments: that is what lets the compiler vectorise them.
SOFTKOOP_STAGE_CLONES __attribute__((noinline)) int series_factors(
    const double* __restrict w, int ne, double scale, double* __restrict sinc,
    double* __restrict cosc) {
  const double s2 = scale * scale;
  int large = 0;  // an integer sum vectorises, a floating max would not
  for (int k = 0; k < ne; ++k) {
    const double t = s2 * (w[k] * w[k] + w[ne + k] * w[ne + k] + w[2 * ne + k] * w[2 * ne + k]);
    large += !(t < kSeriesBound);
    double ps = kSinc[8], pc = kCosc[8];
    for (int n = 7; n >= 0; --n) {
      ps = ps * t + kSinc[n];
      pc = pc * t + kCosc[n];
    }
    sinc[k] = scale * ps;
    cosc[k] = s2 * pc;
  }
  return large;
}

// Four elements as one value of GCC's vector extension (split into two SSE2 halves by the
// baseline copy, one AVX2 register in the Haswell copy): the compiler's own vectoriser does not
// take the element loop below (12 loads and 9 stores 'ne' apart).
typedef double V4 __attribute__((vector_size(32)));
// The helpers below are inlined into the copies above; GCC's note that a 32-byte vector
// argument's ABI differs without AVX concerns calls across units, which never happen here.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"

__attribute__((always_inline)) inline V4 load4(const double* p) {
  V4 v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
__attribute__((always_inline)) inline void store4(double* p, const V4& v) { __builtin_memcpy(p, &v, sizeof v); }
inline double load1(const double* p) { return *p; }
inline void store1(double* p, const double& v) { *p = v; }

// Q = R·Q₀ at elements k.. (one or four, T = double or V4), R = I − sinθ[v̂]× + (1 − cosθ)[v̂]×²
// (rotate_in_place) from the factors of series_factors; the same operations in either width.
template <class T, T (*Load)(const double*), void (*Store)(double*, const T&)>
__attribute__((always_inline)) inline void rotate_at(const double* q0, const double* w, int ne, const double* sinc,
                      const double* cosc, double* q, int k) {
  const T a0 = Load(w + k), a1 = Load(w + ne + k), a2 = Load(w + 2 * ne + k);
  const T sn = Load(sinc + k), c = Load(cosc + k);
  const T sv0 = sn * a0, sv1 = sn * a1, sv2 = sn * a2;
  const T c00 = c * a0 * a0, c11 = c * a1 * a1, c22 = c * a2 * a2;
  const T c01 = c * a0 * a1, c02 = c * a0 * a2, c12 = c * a1 * a2;
  const T r00 = 1.0 - (c11 + c22), r11 = 1.0 - (c00 + c22), r22 = 1.0 - (c00 + c11);
  const T r01 = sv2 + c01, r10 = -sv2 + c01;
  const T r02 = -sv1 + c02, r20 = sv1 + c02;
  const T r12 = sv0 + c12, r21 = -sv0 + c12;
  // column j of Q₀ is (Q₀(0,j), Q₀(1,j), Q₀(2,j)) = rows j, 3 + j, 6 + j
  for (int j = 0; j < 3; ++j) {
    const T x = Load(q0 + j * ne + k), y = Load(q0 + (3 + j) * ne + k),
            z = Load(q0 + (6 + j) * ne + k);
    Store(q + j * ne + k, r00 * x + r01 * y + r02 * z);
    Store(q + (3 + j) * ne + k, r10 * x + r11 * y + r12 * z);
    Store(q + (6 + j) * ne + k, r20 * x + r21 * y + r22 * z);
  }
}

#pragma GCC diagnostic pop

SOFTKOOP_STAGE_CLONES void rotate_by_factors(const double* q0, const double* w, int ne,
                                             const double* sinc, const double* cosc, double* q) {
  int k = 0;
  for (; k + 4 <= ne; k += 4) rotate_at<V4, load4, store4>(q0, w, ne, sinc, cosc, q, k);
  for (; k < ne; ++k) rotate_at<double, load1, store1>(q0, w, ne, sinc, cosc, q, k);
}

}  // namespace

void rotate_stage(const double* q0, const double* w, int ne, double scale, double* q,
                  double* scratch) {
  double* sinc = scratch;
  double* cosc = scratch + ne;
  // NaN/inf in ω make the polynomials NaN/inf, and so the rotated directors: the Newton loop
  // reports it. A finite θ ≥ 1 takes the closed form.
  if (series_factors(w, ne, scale, sinc, cosc) > 0)
    for (int k = 0; k < ne; ++k) {
      const double ww = w[k] * w[k] + w[ne + k] * w[ne + k] + w[2 * ne + k] * w[2 * ne + k];
      if (!(scale * scale * ww >= kSeriesBound)) continue;
      const double n = std::sqrt(ww), theta = scale * n;
      sinc[k] = std::sin(theta) / n;
      cosc[k] = (1.0 - std::cos(theta)) / ww;
    }
  rotate_by_factors(q0, w, ne, sinc, cosc, q);
}

}  // namespace softkoop::rod
