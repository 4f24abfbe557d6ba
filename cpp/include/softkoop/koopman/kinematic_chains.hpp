#pragma once
// Kinematic coordinates of tracking points grouped into chains: the encoding q = κ(y).
//
// The tracking points of each rod form a chain from its base. Segment i (point i to point
// i+1) is described by its length l_i and the rotation vector ω_i = (ω_x, ω_y, 0) of the
// minimal rotation taking the previous segment's frame axis d3 onto the segment's tangent,
// expressed in the previous frame (docs/identification.md, "Kinematic observables"):
//
//   t_loc = F_{i-1}^T t_i,  ω_i = atan2(|e3 × t_loc|, e3·t_loc) (e3 × t_loc) / |e3 × t_loc|,
//
// with the frames transported along the chain, F_i = F_{i-1} exp([ω_i]×). Layout of q: per
// chain [base xyz if the base is free] + [ω_x, ω_y, l] per segment, then the xyz of every point
// in no chain. Encoding and decoding are the per-sample hot path of the kinematic controllers;
// the Python class softkoop.kinematics.KinematicChains holds the construction and the jacobian.

#include <vector>

#include "softkoop/common/types.hpp"

namespace softkoop::koopman {

class KinematicChains {
 public:
  /// `chains`: point indices of each chain, base first (each point in at most one chain, at
  /// least 2 per chain); `base_frames`: frame F_{-1} (columns d1, d2, d3) of each chain's base;
  /// `free_bases`: whether each chain's base position is a coordinate (else it is fixed).
  KinematicChains(Index n_points, std::vector<std::vector<Index>> chains,
                  std::vector<Mat3> base_frames, std::vector<bool> free_bases);

  Index n_points() const { return n_points_; }
  Index n_outputs() const { return 3 * n_points_; }
  Index n_coordinates() const { return n_coordinates_; }

  /// Coordinates of outputs: Y (S, 3 n_points) row-major [m] -> Q (S, n_coordinates).
  /// Throws InvalidArgument when two consecutive points of a chain coincide or a segment folds
  /// back onto the previous one (relative rotation of π, where ω is singular).
  void encode(CRef<RowMatX> Y, Ref<RowMatX> Q) const;

  /// Positions of coordinates by forward kinematics, the inverse of `encode`:
  /// Q (S, n_coordinates) -> Y (S, 3 n_points) [m]. `base_positions` (n_chains, 3) gives the
  /// positions of the fixed bases (the rows of free bases are not read). This is the per-sample
  /// read-out y = FK(q) of the kinematic models' rollouts.
  void decode(CRef<RowMatX> Q, CRef<RowMatX> base_positions, Ref<RowMatX> Y) const;

  Index n_chains() const { return static_cast<Index>(chains_.size()); }

 private:
  Index n_points_;
  std::vector<std::vector<Index>> chains_;
  std::vector<Mat3> base_frames_;
  std::vector<Index> base_at_;  // offset of a free base's xyz in q, or -1
  std::vector<Index> offset_;   // offset of each chain's first segment in q
  std::vector<Index> loose_;    // points in no chain
  Index loose_at_ = 0;
  Index n_coordinates_ = 0;
};

}  // namespace softkoop::koopman
