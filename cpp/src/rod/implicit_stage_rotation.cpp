// The implicit stepper's stage rotation (implicit_stage_rotation.hpp).
#include "softkoop/rod/implicit_stage_rotation.hpp"

#include <cmath>

// A copy for AVX2 + FMA chosen at load time where the baseline has neither: the loops below are
// plain element-wise arithmetic, 4 lanes wide there instead of 2.
#if defined(__x86_64__) && defined(__linux__) && !defined(__AVX2__) && defined(__GNUC__) && \
    !defined(__clang__)
#define SOFTKOOP_STAGE_CLONES __attribute__((target_clones("arch=haswell", "default")))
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

SOFTKOOP_STAGE_CLONES void rotate_stage(const double* __restrict q0, const double* __restrict w,
                                        int ne, double scale, double* __restrict q,
                                        double* __restrict scratch) {
  const double* w0 = w;
  const double* w1 = w + ne;
  const double* w2 = w + 2 * ne;
  // sinθ/|ω| = scale·(sinθ/θ) and (1 − cosθ)/|ω|² = scale²·(1 − cosθ)/θ²
  double* sinc = scratch;
  double* cosc = scratch + ne;
  const double s2 = scale * scale;
  bool all_small = true;
  for (int k = 0; k < ne; ++k) {
    const double t = s2 * (w0[k] * w0[k] + w1[k] * w1[k] + w2[k] * w2[k]);
    all_small &= t < kSeriesBound;
    double ps = kSinc[8], pc = kCosc[8];
    for (int n = 7; n >= 0; --n) {
      ps = ps * t + kSinc[n];
      pc = pc * t + kCosc[n];
    }
    sinc[k] = scale * ps;
    cosc[k] = s2 * pc;
  }
  if (!all_small)
    for (int k = 0; k < ne; ++k) {
      const double ww = w0[k] * w0[k] + w1[k] * w1[k] + w2[k] * w2[k];
      if (s2 * ww < kSeriesBound) continue;
      // closed form (a NaN ω gives NaN entries, which the Newton loop reports)
      const double n = std::sqrt(ww), theta = scale * n;
      sinc[k] = std::sin(theta) / n;
      cosc[k] = (1.0 - std::cos(theta)) / ww;
    }
  for (int k = 0; k < ne; ++k) {
    const double a0 = w0[k], a1 = w1[k], a2 = w2[k];
    const double sv0 = sinc[k] * a0, sv1 = sinc[k] * a1, sv2 = sinc[k] * a2;
    const double c = cosc[k];
    const double c00 = c * a0 * a0, c11 = c * a1 * a1, c22 = c * a2 * a2;
    const double c01 = c * a0 * a1, c02 = c * a0 * a2, c12 = c * a1 * a2;
    // R = I − sinθ[v̂]× + (1 − cosθ)[v̂]×² (rotate_in_place), Q = R·Q₀
    const double r00 = 1.0 - (c11 + c22), r11 = 1.0 - (c00 + c22), r22 = 1.0 - (c00 + c11);
    const double r01 = sv2 + c01, r10 = -sv2 + c01;
    const double r02 = -sv1 + c02, r20 = sv1 + c02;
    const double r12 = sv0 + c12, r21 = -sv0 + c12;
    for (int j = 0; j < 3; ++j) {
      const double a = q0[j * ne + k], b = q0[(3 + j) * ne + k], cc = q0[(6 + j) * ne + k];
      q[j * ne + k] = r00 * a + r01 * b + r02 * cc;
      q[(3 + j) * ne + k] = r10 * a + r11 * b + r12 * cc;
      q[(6 + j) * ne + k] = r20 * a + r21 * b + r22 * cc;
    }
  }
}

}  // namespace softkoop::rod
