#include "softkoop/koopman/deep/forward_kinematics.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"

namespace softkoop::koopman::deep {

namespace {

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

// Below this angle the rotation coefficients use their Taylor series (as softkoop.kinematics).
constexpr double kSmallAngle = 1e-4;

// exp([ω]×) and (optionally) J_l(ω) for ω = (wx, wy, 0): R = I + a K + b K², J = I + b K + c K²
// with a = sinθ/θ, b = (1 − cosθ)/θ², c = (θ − sinθ)/θ³.
void rotation(double wx, double wy, Mat3& R, Mat3* J) {
  const double t2 = wx * wx + wy * wy, t = std::sqrt(t2);
  double a, b, c;
  if (t < kSmallAngle) {
    a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
    b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
    c = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
  } else {
    a = std::sin(t) / t;
    b = (1.0 - std::cos(t)) / t2;
    c = (t - std::sin(t)) / (t2 * t);
  }
  Mat3 K = Mat3::Zero();
  K(0, 2) = wy;
  K(1, 2) = -wx;
  K(2, 0) = -wy;
  K(2, 1) = wx;
  const Mat3 K2 = K * K;
  R = Mat3::Identity() + a * K + b * K2;
  if (J) *J = Mat3::Identity() + b * K + c * K2;
}

}  // namespace

ForwardKinematics::ForwardKinematics(Index n_points, std::vector<std::vector<Index>> chains,
                                     std::vector<Mat3> base_frames,
                                     std::vector<std::optional<Vec3>> fixed_bases)
    : n_points_(n_points) {
  require(n_points >= 1, "n_points: must be >= 1");
  require(!chains.empty(), "chains: at least one chain of tracking points is needed");
  require(base_frames.size() == chains.size(), "base_frames: expected one frame per chain");
  require(fixed_bases.size() == chains.size(),
          "fixed_bases: expected one entry per chain (a position or None)");
  std::vector<char> seen(static_cast<std::size_t>(n_points), 0);
  Index off = 0;
  for (std::size_t ci = 0; ci < chains.size(); ++ci) {
    std::ostringstream name;
    name << "chains[" << ci << "]";
    require(chains[ci].size() >= 2, name.str() + ": a chain needs at least 2 points");
    for (Index j : chains[ci]) {
      require(j >= 0 && j < n_points && !seen[static_cast<std::size_t>(j)],
              name.str() + ": point index out of range or in another chain");
      seen[static_cast<std::size_t>(j)] = 1;
    }
    const Mat3& F = base_frames[ci];
    require(F.allFinite() && (F.transpose() * F - Mat3::Identity()).cwiseAbs().maxCoeff() < 1e-10 &&
                F.determinant() > 0,
            "base_frames: expected rotation matrices (orthonormal, det +1)");
    Chain c;
    c.points = chains[ci];
    c.frame = F;
    if (fixed_bases[ci]) {
      require(fixed_bases[ci]->allFinite(), "fixed_bases: contain NaN or inf");
      c.base = *fixed_bases[ci];
    } else {
      c.base_at = off;
      off += 3;
    }
    c.offset = off;
    off += 3 * static_cast<Index>(c.points.size() - 1);
    chains_.push_back(std::move(c));
  }
  loose_at_ = off;
  for (Index j = 0; j < n_points; ++j)
    if (!seen[static_cast<std::size_t>(j)]) loose_.push_back(j);
  n_coordinates_ = off + 3 * static_cast<Index>(loose_.size());
}

template <class S>
void ForwardKinematics::forward(const S* Q, Index ldq, Index n, S* Y, Index ldy) const {
  Mat3 R;
  for (Index s = 0; s < n; ++s) {
    const S* q = Q + s * ldq;
    S* y = Y + s * ldy;
    for (const Chain& c : chains_) {
      Vec3 p = c.base_at >= 0 ? Vec3(q[c.base_at], q[c.base_at + 1], q[c.base_at + 2]) : c.base;
      Mat3 F = c.frame;
      for (Index r = 0; r < 3; ++r) y[3 * c.points[0] + r] = S(p[r]);
      for (std::size_t i = 0; i + 1 < c.points.size(); ++i) {
        const S* seg = q + c.offset + 3 * static_cast<Index>(i);
        rotation(seg[0], seg[1], R, nullptr);
        F = F * R;
        p += double(seg[2]) * F.col(2);
        for (Index r = 0; r < 3; ++r) y[3 * c.points[i + 1] + r] = S(p[r]);
      }
    }
    for (std::size_t k = 0; k < loose_.size(); ++k)
      for (Index r = 0; r < 3; ++r)
        y[3 * loose_[k] + r] = q[loose_at_ + 3 * static_cast<Index>(k) + r];
  }
}

template <class S>
void ForwardKinematics::backward(const S* Q, Index ldq, Index n, const S* G, Index ldg, S* dQ,
                                 Index lddq) const {
  Mat3 R, J;
  std::vector<Vec3> P, T, mu0, mu1;
  for (Index s = 0; s < n; ++s) {
    const S* q = Q + s * ldq;
    const S* g = G + s * ldg;
    S* d = dQ + s * lddq;
    for (const Chain& c : chains_) {
      const std::size_t np = c.points.size();
      P.resize(np);
      T.resize(np - 1);
      mu0.resize(np - 1);
      mu1.resize(np - 1);
      P[0] = c.base_at >= 0 ? Vec3(q[c.base_at], q[c.base_at + 1], q[c.base_at + 2]) : c.base;
      Mat3 F = c.frame;
      for (std::size_t i = 0; i + 1 < np; ++i) {  // the forward sweep, keeping t_i, μ_i, p_i
        const S* seg = q + c.offset + 3 * static_cast<Index>(i);
        rotation(seg[0], seg[1], R, &J);
        const Mat3 FJ = F * J;
        mu0[i] = FJ.col(0);
        mu1[i] = FJ.col(1);
        F = F * R;
        T[i] = F.col(2);
        P[i + 1] = P[i] + double(seg[2]) * T[i];
      }
      Vec3 Gs = Vec3::Zero(), Ms = Vec3::Zero();  // Σ_{j>i} g_j, Σ_{j>i} p_j × g_j
      for (std::size_t i = np - 1; i-- > 0;) {
        const Index pj = c.points[i + 1];
        const Vec3 gj(g[3 * pj], g[3 * pj + 1], g[3 * pj + 2]);
        Gs += gj;
        Ms += P[i + 1].cross(gj);
        const Vec3 arm = Ms - P[i].cross(Gs);
        S* seg = d + c.offset + 3 * static_cast<Index>(i);
        seg[0] = S(mu0[i].dot(arm));
        seg[1] = S(mu1[i].dot(arm));
        seg[2] = S(T[i].dot(Gs));
      }
      if (c.base_at >= 0) {
        const Index p0 = c.points[0];
        const Vec3 g0(g[3 * p0], g[3 * p0 + 1], g[3 * p0 + 2]);
        for (Index r = 0; r < 3; ++r) d[c.base_at + r] = S(Gs[r] + g0[r]);
      }
    }
    for (std::size_t k = 0; k < loose_.size(); ++k)
      for (Index r = 0; r < 3; ++r)
        d[loose_at_ + 3 * static_cast<Index>(k) + r] = g[3 * loose_[k] + r];
  }
}

template void ForwardKinematics::forward<float>(const float*, Index, Index, float*, Index) const;
template void ForwardKinematics::forward<double>(const double*, Index, Index, double*, Index) const;
template void ForwardKinematics::backward<float>(const float*, Index, Index, const float*, Index,
                                                 float*, Index) const;
template void ForwardKinematics::backward<double>(const double*, Index, Index, const double*, Index,
                                                  double*, Index) const;

}  // namespace softkoop::koopman::deep
