#pragma once
// Training samples for the multi-step losses: windows (y_k, …, y_{k+S}; u_k, …, u_{k+S−1}) taken
// inside trajectories only (a window never straddles two trajectories, as for EDMD snapshot
// pairs, docs/theory/koopman.md §3).

#include <Eigen/Core>
#include <vector>

#include "softkoop/koopman/deep/autoencoder.hpp"

namespace softkoop::koopman::deep {

template <class S>
class TrajectoryWindows {
 public:
  using Mat = MatT<S>;

  /// Y: (p × Σ(T_i+1)) states of all trajectories one after another; U: (m × Σ T_i) inputs;
  /// lengths: T_i (number of inputs) of each trajectory; n_steps: S >= 1. Trajectories shorter
  /// than S contribute no window. Throws InvalidArgument on inconsistent sizes, non-finite data
  /// or when no window exists at all.
  TrajectoryWindows(Mat Y, Mat U, const std::vector<Index>& lengths, int n_steps);

  Index size() const { return static_cast<Index>(state_col_.size()); }
  int n_steps() const { return n_steps_; }
  Index n_outputs() const { return Y_.rows(); }
  Index n_inputs() const { return U_.rows(); }

  /// Gather windows ids[0..n) into X[j] (p × n), j = 0..S, and Us[j] (m × n), j = 0..S−1.
  void gather(const Index* ids, Index n, std::vector<Mat>& X, std::vector<Mat>& Us) const;

 private:
  Mat Y_, U_;
  int n_steps_;
  std::vector<Index> state_col_, input_col_;
};

}  // namespace softkoop::koopman::deep
