#pragma once
// Exact forward kinematics of tracking-point chains and its vector-Jacobian product
// (docs/identification.md, "Kinematic observables"; the same map as softkoop.kinematics).
//
// The tracking points of each chain are reached from the chain's base by segments i with a
// rotation vector ω_i = (ω_ix, ω_iy, 0) relative to the previous segment's frame and a length
// l_i:
//
//   F_i = F_{i-1} exp([ω_i]×),   p_{i+1} = p_i + l_i F_i e3,   F_{-1} = the chain's base frame.
//
// Coordinates q, per chain: [base xyz if the base is free] then (ω_ix, ω_iy, l_i) per segment;
// after all chains the xyz of points in no chain. Outputs y = [p_0, p_1, ...] (3 per point).
//
// The gradient is the transposed Jacobian applied to an output gradient g (reverse mode):
//   ∂L/∂l_i = t_i · G_{i+1},   ∂L/∂ω_{i,a} = μ_{i,a} · (M_{i+1} − p_i × G_{i+1}),
// with G_k = Σ_{j>=k} g_j, M_k = Σ_{j>=k} p_j × g_j over the chain's later points, t_i = F_i e3
// and μ_{i,a} = F_{i-1} J_l(ω_i) e_a (J_l the left Jacobian of SO(3)), so one sweep back along
// each chain costs O(points).

#include <Eigen/Core>
#include <optional>
#include <vector>

namespace softkoop::koopman::deep {

class ForwardKinematics {
 public:
  using Index = Eigen::Index;

  /// chains: point indices of each chain, base first (>= 2 points, each point in one chain at
  /// most); base_frames: one rotation matrix per chain (columns d1, d2, d3); fixed_bases: the
  /// clamped base position of each chain, or nullopt for a base whose position is a coordinate.
  /// Throws InvalidArgument naming the argument on bad input.
  ForwardKinematics(Index n_points, std::vector<std::vector<Index>> chains,
                    std::vector<Eigen::Matrix3d> base_frames,
                    std::vector<std::optional<Eigen::Vector3d>> fixed_bases);

  Index n_points() const { return n_points_; }
  Index n_outputs() const { return 3 * n_points_; }
  Index n_coordinates() const { return n_coordinates_; }

  /// Y (n_outputs × n) = FK(Q), Q (n_coordinates × n); column-major with leading dimensions.
  template <class S>
  void forward(const S* Q, Index ldq, Index n, S* Y, Index ldy) const;
  /// dQ (n_coordinates × n) = J(Q)ᵀ G, G (n_outputs × n): the gradient through the map
  /// (written, not added).
  template <class S>
  void backward(const S* Q, Index ldq, Index n, const S* G, Index ldg, S* dQ, Index lddq) const;

 private:
  struct Chain {
    std::vector<Index> points;
    Eigen::Matrix3d frame;
    Eigen::Vector3d base;
    Index base_at = -1;  // offset of the free base's xyz in q, -1 if fixed
    Index offset = 0;    // offset of the first segment's (ω_x, ω_y, l)
  };
  Index n_points_ = 0, n_coordinates_ = 0, loose_at_ = 0;
  std::vector<Chain> chains_;
  std::vector<Index> loose_;
};

}  // namespace softkoop::koopman::deep
