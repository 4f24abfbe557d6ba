#include "softkoop/koopman/kinematic_chains.hpp"

#include <Eigen/LU>
#include <cmath>
#include <string>
#include <utility>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::koopman {
namespace {

constexpr double kSmall = 1e-4;  // below this angle sinθ/θ and (1-cosθ)/θ² use their series
constexpr double kPi = 3.14159265358979323846;

double sinc(double t) {
  if (t < kSmall) {
    const double t2 = t * t;
    return 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
  }
  return std::sin(t) / t;
}

double one_minus_cos_over_sq(double t) {
  if (t < kSmall) {
    const double t2 = t * t;
    return 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
  }
  return (1.0 - std::cos(t)) / (t * t);
}

// exp([ω]×) for ω = (wx, wy, 0) (Rodrigues): I + a K + b K².
Mat3 rotation(double wx, double wy) {
  const double theta = std::sqrt(wx * wx + wy * wy);
  Mat3 K;
  K << 0.0, 0.0, wy, 0.0, 0.0, -wx, -wy, wx, 0.0;
  return Mat3::Identity() + sinc(theta) * K + one_minus_cos_over_sq(theta) * (K * K);
}

}  // namespace

KinematicChains::KinematicChains(Index n_points, std::vector<std::vector<Index>> chains,
                                 std::vector<Mat3> base_frames, std::vector<bool> free_bases)
    : n_points_(n_points), chains_(std::move(chains)), base_frames_(std::move(base_frames)) {
  require(n_points_ >= 1, "n_points: expected at least one tracking point");
  require(!chains_.empty(), "chains: at least one chain of tracking points is needed");
  const auto n_chains = static_cast<Index>(chains_.size());
  require(static_cast<Index>(base_frames_.size()) == n_chains,
          "base_frames: expected one frame per chain (" + std::to_string(n_chains) + ")");
  require(static_cast<Index>(free_bases.size()) == n_chains,
          "free_bases: expected one flag per chain (" + std::to_string(n_chains) + ")");
  std::vector<bool> seen(static_cast<size_t>(n_points_), false);
  Index off = 0;
  for (Index c = 0; c < n_chains; ++c) {
    const auto& chain = chains_[static_cast<size_t>(c)];
    const std::string name = "chains[" + std::to_string(c) + "]";
    require(chain.size() >= 2, name + ": a chain needs at least 2 points");
    for (Index j : chain) {
      require(j >= 0 && j < n_points_ && !seen[static_cast<size_t>(j)],
              name + ": point " + std::to_string(j) + " is out of range [0, " +
                  std::to_string(n_points_) + ") or in another chain");
      seen[static_cast<size_t>(j)] = true;
    }
    const Mat3& F = base_frames_[static_cast<size_t>(c)];
    require(
        F.allFinite() && (F.transpose() * F - Mat3::Identity()).cwiseAbs().maxCoeff() <= 1e-10 &&
            F.determinant() > 0.0,
        "base_frames[" + std::to_string(c) + "]: expected a rotation matrix (orthonormal, det +1)");
    if (free_bases[static_cast<size_t>(c)]) {
      base_at_.push_back(off);
      off += 3;
    } else {
      base_at_.push_back(-1);
    }
    offset_.push_back(off);
    off += 3 * static_cast<Index>(chain.size() - 1);
  }
  for (Index j = 0; j < n_points_; ++j)
    if (!seen[static_cast<size_t>(j)]) loose_.push_back(j);
  loose_at_ = off;
  n_coordinates_ = off + 3 * static_cast<Index>(loose_.size());
}

void KinematicChains::encode(CRef<RowMatX> Y, Ref<RowMatX> Q) const {
  require(Y.cols() == n_outputs(), "Y: expected " + std::to_string(n_outputs()) +
                                       " columns (3 per tracking point), got " +
                                       std::to_string(Y.cols()));
  require(Q.rows() == Y.rows() && Q.cols() == n_coordinates_,
          "Q: expected shape (" + std::to_string(Y.rows()) + ", " + std::to_string(n_coordinates_) +
              ")");
  for (Index s = 0; s < Y.rows(); ++s) {
    auto point = [&](Index j) { return Vec3(Y(s, 3 * j), Y(s, 3 * j + 1), Y(s, 3 * j + 2)); };
    for (size_t c = 0; c < chains_.size(); ++c) {
      const auto& chain = chains_[c];
      if (base_at_[c] >= 0) Q.row(s).segment<3>(base_at_[c]) = point(chain[0]).transpose();
      Mat3 F = base_frames_[c];
      for (size_t i = 0; i + 1 < chain.size(); ++i) {
        const Vec3 v = point(chain[i + 1]) - point(chain[i]);
        const double length = v.norm();
        if (!(length > 0.0))
          throw InvalidArgument("Y: tracking points " + std::to_string(chain[i]) + " and " +
                                std::to_string(chain[i + 1]) +
                                " coincide (or are not finite); the segment has no direction");
        const Vec3 t = F.transpose() * v / length;
        const double angle = std::atan2(std::hypot(t.x(), t.y()), t.z());
        if (angle > kPi - 1e-6)
          throw InvalidArgument("Y: segment " + std::to_string(chain[i]) + "->" +
                                std::to_string(chain[i + 1]) +
                                " folds back onto the previous one (relative rotation of pi): the "
                                "kinematic coordinates are singular there");
        const double a = sinc(angle);  // ω = angle/sin(angle) · (−t_y, t_x)
        const double wx = -t.y() / a, wy = t.x() / a;
        const Index at = offset_[c] + 3 * static_cast<Index>(i);
        Q(s, at) = wx;
        Q(s, at + 1) = wy;
        Q(s, at + 2) = length;
        F = F * rotation(wx, wy);
      }
    }
    for (size_t k = 0; k < loose_.size(); ++k)
      Q.row(s).segment<3>(loose_at_ + 3 * static_cast<Index>(k)) = point(loose_[k]).transpose();
  }
}

void KinematicChains::decode(CRef<RowMatX> Q, CRef<RowMatX> base_positions, Ref<RowMatX> Y) const {
  require(Q.cols() == n_coordinates_, "Q: expected " + std::to_string(n_coordinates_) +
                                          " columns (the kinematic coordinates), got " +
                                          std::to_string(Q.cols()));
  require(base_positions.rows() == n_chains() && base_positions.cols() == 3,
          "base_positions: expected shape (" + std::to_string(n_chains()) + ", 3)");
  require(
      Y.rows() == Q.rows() && Y.cols() == n_outputs(),
      "Y: expected shape (" + std::to_string(Q.rows()) + ", " + std::to_string(n_outputs()) + ")");
  for (Index s = 0; s < Q.rows(); ++s) {
    for (size_t c = 0; c < chains_.size(); ++c) {
      const auto& chain = chains_[c];
      Vec3 p = base_at_[c] >= 0 ? Vec3(Q.row(s).segment<3>(base_at_[c]).transpose())
                                : Vec3(base_positions.row(static_cast<Index>(c)).transpose());
      Y.row(s).segment<3>(3 * chain[0]) = p.transpose();
      Mat3 F = base_frames_[c];
      for (size_t i = 0; i + 1 < chain.size(); ++i) {
        const Index at = offset_[c] + 3 * static_cast<Index>(i);
        F = F * rotation(Q(s, at), Q(s, at + 1));
        p += Q(s, at + 2) * F.col(2);
        Y.row(s).segment<3>(3 * chain[i + 1]) = p.transpose();
      }
    }
    for (size_t k = 0; k < loose_.size(); ++k)
      Y.row(s).segment<3>(3 * loose_[k]) =
          Q.row(s).segment<3>(loose_at_ + 3 * static_cast<Index>(k));
  }
}

}  // namespace softkoop::koopman
