#pragma once
// Kinematic decoder head of the deep Koopman autoencoder (docs/deep_koopman.md, "Kinematic
// decoder"): the decoder MLP outputs a scaled bending state q̃ (relative rotations and segment
// lengths of the tracking-point chains, forward_kinematics.hpp) for each of n_blocks output
// blocks (the current output and, with delays, the delayed ones), optionally followed by a
// residual r in scaled output units; the head maps them to the scaled outputs
//
//   q = q_c + q_h ⊙ q̃,   ŷ = (FK(q) − y_c) ⊘ y_h (+ r),
//
// (q_c, q_h) and (y_c, y_h) the centres and half-ranges of the coordinates and the outputs on
// the training data, so the head keeps the network's [-1, 1] scaling and its positions are
// the exact forward kinematics of the learned bending state.

#include <Eigen/Core>
#include <memory>

#include "softkoop/koopman/deep/forward_kinematics.hpp"

namespace softkoop::koopman::deep {

class KinematicDecoder {
 public:
  using Index = Eigen::Index;
  template <class S>
  using Mat = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;

  /// y_centre, y_half_range: n_blocks · fk.n_outputs() entries (every block's scaler);
  /// q_centre, q_half_range: fk.n_coordinates() entries (the same for every block).
  /// Throws InvalidArgument naming the argument (sizes, non-finite, half-ranges <= 0).
  KinematicDecoder(std::shared_ptr<const ForwardKinematics> fk, Index n_blocks, bool residual,
                   Eigen::VectorXd y_centre, Eigen::VectorXd y_half_range, Eigen::VectorXd q_centre,
                   Eigen::VectorXd q_half_range);

  const ForwardKinematics& kinematics() const { return *fk_; }
  Index n_blocks() const { return n_blocks_; }
  bool residual() const { return residual_; }
  /// Rows the decoder MLP outputs: n_blocks · n_coordinates (+ n_blocks · n_outputs residual).
  Index input_rows() const;
  /// Rows of ŷ: n_blocks · n_outputs.
  Index output_rows() const { return n_blocks_ * fk_->n_outputs(); }

  /// ŷ (output_rows × n) from the MLP output raw (input_rows × n); Q receives the physical
  /// coordinates (n_blocks · n_coordinates × n) that backward needs.
  template <class S>
  void forward(const Mat<S>& raw, Mat<S>& Q, Mat<S>& Y) const;
  /// ∂L/∂raw (input_rows × n) from ∂L/∂ŷ (output_rows × n) and forward's Q.
  template <class S>
  void backward(const Mat<S>& Q, const Mat<S>& gY, Mat<S>& graw) const;

 private:
  std::shared_ptr<const ForwardKinematics> fk_;
  Index n_blocks_ = 1;
  bool residual_ = false;
  Eigen::VectorXd y_centre_, y_half_, q_centre_, q_half_;
};

}  // namespace softkoop::koopman::deep
