#pragma once
// Per-element rotation kernels of the discrete Cosserat rod (shared/design/cosserat.md §3.4–3.5).
//
// Directors are stored as row-major 3x3 blocks Q whose *rows* are d1, d2, d3 (lab components),
// so Q·w_lab gives local components. The float operation order follows PyElastica 1.0.0
// (elastica/_rotations.py) so that trajectories agree to round-off.

#include <Eigen/Core>
#include <cmath>

#include "softkoop/common/types.hpp"

namespace softkoop::rod {

/// Row-major 3x3 matrix: memory of a std::vector<Mat3R> is numpy (N, 3, 3) C-order.
using Mat3R = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

/// sin θ and 1 − cos θ. For |θ| < 1e-2 (every PositionVerlet half step of a stable run) a
/// Taylor series exact to round-off (truncation < 1e-22) replaces two libm calls; above it
/// falls back to std::sin / std::cos like PyElastica. Differences are at the 1e-16 level.
inline void sin_and_one_minus_cos(double theta, double& s, double& c1) {
  if (std::abs(theta) < 1e-2) {
    const double t2 = theta * theta;
    // Horner form with compile-time reciprocal factorials (no divisions on the hot path).
    s = theta * (1.0 + t2 * (-1.0 / 6.0 + t2 * (1.0 / 120.0 + t2 * (-1.0 / 5040.0 + t2 * (1.0 / 362880.0)))));
    c1 = t2 * (0.5 + t2 * (-1.0 / 24.0 + t2 * (1.0 / 720.0 + t2 * (-1.0 / 40320.0 + t2 * (1.0 / 3628800.0)))));
  } else {
    s = std::sin(theta);
    c1 = 1.0 - std::cos(theta);
  }
}

/// Q ← R(scale·ω)·Q with R(u) = exp(−[u]×) (Rodrigues, §3.5). `omega` is in the local frame.
/// The axis is normalised with |ω| + 1e-14 and the angle is |ω|·scale, as PyElastica does.
inline void rotate_in_place(Mat3R& Q, double scale, const double* omega) {
  double v0 = omega[0], v1 = omega[1], v2 = omega[2];
  double theta = std::sqrt(v0 * v0 + v1 * v1 + v2 * v2);
  const double inv = 1.0 / (theta + 1e-14);  // one division instead of three (≤ 1 ulp apart)
  v0 *= inv;
  v1 *= inv;
  v2 *= inv;
  theta *= scale;
  double s, c1;
  sin_and_one_minus_cos(theta, s, c1);
  Mat3R R;
  R(0, 0) = 1.0 - c1 * (v1 * v1 + v2 * v2);
  R(1, 1) = 1.0 - c1 * (v0 * v0 + v2 * v2);
  R(2, 2) = 1.0 - c1 * (v0 * v0 + v1 * v1);
  R(0, 1) = s * v2 + c1 * v0 * v1;
  R(1, 0) = -s * v2 + c1 * v0 * v1;
  R(0, 2) = -s * v1 + c1 * v0 * v2;
  R(2, 0) = s * v1 + c1 * v0 * v2;
  R(1, 2) = s * v0 + c1 * v1 * v2;
  R(2, 1) = -s * v0 + c1 * v1 * v2;
  Mat3R out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = R(i, 0) * Q(0, j) + R(i, 1) * Q(1, j) + R(i, 2) * Q(2, j);
  Q = out;
}

/// Axis-angle vector u with Q1 ≈ exp(−[u]×)·Q0, i.e. vec(log(Q0·Q1ᵀ)) (§3.4, PyElastica
/// `_inv_rotate` on the pair (Q0, Q1)). The trace is clipped to [−1, 3]; θ gets +1e-14.
inline Vec3 inv_rotate(const Mat3R& Q0, const Mat3R& Q1) {
  auto dot = [&](int a, int b) {  // (Q1 Q0ᵀ)_ab = Σ_c Q1[a,c] Q0[b,c]
    return Q1(a, 0) * Q0(b, 0) + Q1(a, 1) * Q0(b, 1) + Q1(a, 2) * Q0(b, 2);
  };
  Vec3 w(dot(2, 1) - dot(1, 2), dot(0, 2) - dot(2, 0), dot(1, 0) - dot(0, 1));
  double trace = (dot(0, 0) + dot(1, 1)) + dot(2, 2);
  trace = std::min(trace, 3.0);
  trace = std::max(trace, -1.0);
  // θ/sin θ with cos θ = 1 − u. For small u (θ < 0.045) use the series
  // acos(1−u)/sqrt(1−(1−u)²) = S(u/2)/sqrt(1−u/2), S(z) = Σ c_n z^n, c_n = (2n)!/(4ⁿ(n!)²(2n+1))
  // (truncation < 1e-19); otherwise PyElastica's acos/sin form. Both agree to ~1e-16.
  const double u = 1.0 - (0.5 * trace - 0.5);
  double ratio;
  if (u < 1e-3) {
    const double z = 0.5 * u;
    const double S = 1.0 + z * (1.0 / 6.0 + z * (3.0 / 40.0 + z * (5.0 / 112.0 + z * (35.0 / 1152.0 + z * (63.0 / 2816.0)))));
    ratio = S / std::sqrt(1.0 - z);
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
