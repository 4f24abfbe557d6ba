#pragma once
// Per-element rotation kernels of the discrete Cosserat rod (docs/theory/rod.md §3).
//
// A director Q is a 3x3 matrix whose *rows* are d1, d2, d3 (lab components), so Q·w_lab gives
// local components. (In a Rod they are stored structure-of-arrays, rod.hpp; these kernels work
// on one gathered row-major block.) The float operation order follows PyElastica 1.0.0
// (elastica/_rotations.py) so that trajectories agree to round-off.

#include <Eigen/Core>
#include <cmath>

#include "softkoop/common/types.hpp"
#include "softkoop/rod/director.hpp"
#include "softkoop/detail/rod_series.hpp"

namespace softkoop::rod {

/// Q ← R(scale·ω)·Q with R(u) = exp(−[u]×) (Rodrigues). `omega` is in the local frame.
/// The axis is normalised with |ω| + 1e-14 and the angle is |ω|·scale, as PyElastica does.
/// `q` is one row-major 3x3 director block (9 doubles).
inline void rotate_in_place(double* q, double scale, const double* omega) {
  using series::fmadd;  // the vector kernels fuse the same products (rod_kernels_impl.hpp rotation)
  const double w0 = omega[0], w1 = omega[1], w2 = omega[2];
  const double ww = fmadd(w2, w2, fmadd(w1, w1, w0 * w0));
  const double t = scale * scale * ww;                 // θ², θ = scale·|ω|
  double sv0, sv1, sv2, c00, c11, c22, c01, c02, c12;  // sinθ·v̂ and (1 − cosθ)·v̂v̂ᵀ
  if (t < 1e-4) {
    // Small angle (every half step of a stable run): sinθ/|ω| = scale·(sinθ/θ) and
    // (1 − cosθ)/|ω|² = scale²·(1 − cosθ)/θ² as series in θ², so no sqrt/division is needed.
    // PyElastica normalises by |ω| + 1e-14; the difference is ~1e-14·scale in the rotation
    // angle (far below round-off of the state).
    double sinc, cosc;
    series::rotation_series(t, scale, scale * scale, sinc, cosc);
    sv0 = sinc * w0;
    sv1 = sinc * w1;
    sv2 = sinc * w2;
    c00 = cosc * w0 * w0;
    c11 = cosc * w1 * w1;
    c22 = cosc * w2 * w2;
    c01 = cosc * w0 * w1;
    c02 = cosc * w0 * w2;
    c12 = cosc * w1 * w2;
  } else {  // PyElastica's form (elastica/_rotations.py::_get_rotation_matrix)
    double theta = std::sqrt(ww);
    const double inv = 1.0 / (theta + 1e-14);
    const double v0 = w0 * inv, v1 = w1 * inv, v2 = w2 * inv;
    theta *= scale;
    const double sn = std::sin(theta), c1 = 1.0 - std::cos(theta);
    sv0 = sn * v0;
    sv1 = sn * v1;
    sv2 = sn * v2;
    c00 = c1 * v0 * v0;
    c11 = c1 * v1 * v1;
    c22 = c1 * v2 * v2;
    c01 = c1 * v0 * v1;
    c02 = c1 * v0 * v2;
    c12 = c1 * v1 * v2;
  }
  // R = I − sinθ[v̂]× + (1 − cosθ)[v̂]×², written as scalars and applied straight into Q (a
  // temporary 3x3 copy caused store-forwarding stalls).
  const double r00 = 1.0 - (c11 + c22);
  const double r11 = 1.0 - (c00 + c22);
  const double r22 = 1.0 - (c00 + c11);
  const double r01 = sv2 + c01;
  const double r10 = -sv2 + c01;
  const double r02 = -sv1 + c02;
  const double r20 = sv1 + c02;
  const double r12 = sv0 + c12;
  const double r21 = -sv0 + c12;
  // R·Q unfused, in PyElastica's order: the directors then carry PyElastica's round-off, to
  // which the energies of strongly pre-curved rods are sensitive (fused, the ring of
  // tests/elastica/test_ring_rod.py leaves its energy tolerance).
  for (int j = 0; j < 3; ++j) {  // row-major: q[3*i + j] = Q(i, j)
    const double a = q[j], b = q[3 + j], c = q[6 + j];
    q[j] = r00 * a + r01 * b + r02 * c;
    q[3 + j] = r10 * a + r11 * b + r12 * c;
    q[6 + j] = r20 * a + r21 * b + r22 * c;
  }
}

inline void rotate_in_place(Mat3R& Q, double scale, const double* omega) {
  rotate_in_place(Q.data(), scale, omega);
}

/// Axis-angle vector u with Q1 ≈ exp(−[u]×)·Q0, i.e. vec(log(Q0·Q1ᵀ)) (the log map, PyElastica
/// `_inv_rotate` on the pair (Q0, Q1)). The trace is clipped to [−1, 3]; θ gets +1e-14.
// Always inlined: the scalar sweep's FMA copy (SOFTKOOP_SCALAR_FMA_CLONES, rod.cpp) then fuses
// with single instructions here too.
__attribute__((always_inline)) inline Vec3 inv_rotate(const Mat3R& Q0, const Mat3R& Q1) {
  // The trace and the antisymmetric part of M = Q1 Q0ᵀ, M_ab = Σ_c Q1[a,c] Q0[b,c], summed over
  // c last: one column of both matrices at a time. PyElastica forms the nine dot products first;
  // this is the same sum in another order (round-off only), chosen because the vector kernels
  // (rod_kernels_impl.hpp voronoi_block) then hold 6 inputs instead of 18 in registers.
  using series::fmadd;  // fused as in the vector kernels
  double trace = 0.0, w0 = 0.0, w1 = 0.0, w2 = 0.0;
  for (int c = 0; c < 3; ++c) {
    const double a0 = Q0(0, c), a1 = Q0(1, c), a2 = Q0(2, c);
    const double b0 = Q1(0, c), b1 = Q1(1, c), b2 = Q1(2, c);
    const double t = fmadd(b2, a2, fmadd(b1, a1, b0 * a0));
    const double x0 = fmadd(b2, a1, -(b1 * a2)), x1 = fmadd(b0, a2, -(b2 * a0)),
                 x2 = fmadd(b1, a0, -(b0 * a1));
    if (c == 0) {
      trace = t, w0 = x0, w1 = x1, w2 = x2;
    } else {
      trace += t, w0 += x0, w1 += x1, w2 += x2;
    }
  }
  Vec3 w(w0, w1, w2);
  trace = std::min(trace, 3.0);
  trace = std::max(trace, -1.0);
  // θ/sin θ with cos θ = 1 − u. With z = u/2 = sin²(θ/2) it is asin(√z)/(√z·√(1 − z)) =
  // Σ a_n zⁿ (rod_series.hpp, 14 terms, truncation < 3e-19 relative) for
  // 1e-3 ≤ u < 0.1 (θ < 0.45 rad, every Voronoi point of a smoothly bent rod; at n_e = 20 the arm's
  // curled states have θ ≈ 0.3, and stay off acos and sin). Checked against
  // 40-digit arithmetic: ≤ 1.2e-16 relative. Otherwise PyElastica's acos/sin form; both agree
  // to round-off (PyElastica's acos near 1 is itself only accurate to ~1e-16/sin θ).
  const double u = 1.0 - (0.5 * trace - 0.5);
  double ratio;
  if (u < 1e-3) {
    // θ < 0.045 (nearly straight rods, e.g. the grids): the shorter form (rod_series.hpp)
    // reaches the same accuracy with fewer terms there, so the 14-term series is kept for the
    // mid range only (timings: benchmarks/results/elastica.md).
    ratio = series::theta_over_sin_short(0.5 * u);
  } else if (u < 0.1) {
    ratio = series::theta_over_sin_mid(0.5 * u);
  } else {
    const double theta = std::acos(0.5 * trace - 0.5) + 1e-14;
    ratio = theta / std::sin(theta);
  }
  return w * (-0.5 * ratio);
}

/// Local-frame matrix-vector product M·v in PyElastica's summation order.
inline Vec3 matvec(const Mat3R& M, const Vec3& v) {
  return Vec3(M(0, 0) * v[0] + M(0, 1) * v[1] + M(0, 2) * v[2],
              M(1, 0) * v[0] + M(1, 1) * v[1] + M(1, 2) * v[2],
              M(2, 0) * v[0] + M(2, 1) * v[1] + M(2, 2) * v[2]);
}

/// Mᵀ·v (local → lab for directors).
inline Vec3 matTvec(const Mat3R& M, const Vec3& v) {
  return Vec3(M(0, 0) * v[0] + M(1, 0) * v[1] + M(2, 0) * v[2],
              M(0, 1) * v[0] + M(1, 1) * v[1] + M(2, 1) * v[2],
              M(0, 2) * v[0] + M(1, 2) * v[1] + M(2, 2) * v[2]);
}

/// a × b in PyElastica's `_batch_cross` order.
inline Vec3 cross(const Vec3& a, const Vec3& b) {
  return Vec3(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]);
}

}  // namespace softkoop::rod
