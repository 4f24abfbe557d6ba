#include "softkoop/koopman/deep/windows.hpp"

#include <sstream>

#include "softkoop/common/checks.hpp"

namespace softkoop::koopman::deep {

template <class S>
TrajectoryWindows<S>::TrajectoryWindows(Mat Y, Mat U, const std::vector<Index>& lengths,
                                        int n_steps)
    : Y_(std::move(Y)), U_(std::move(U)), n_steps_(n_steps) {
  require(n_steps >= 1, "n_steps: the rollout length S must be >= 1");
  require(!lengths.empty(), "Y: no trajectories given");
  require(Y_.rows() >= 1, "Y: needs at least one output channel");
  Index states = 0, inputs = 0;
  for (Index T : lengths) {
    require(T >= 0, "lengths: trajectory lengths must be >= 0");
    states += T + 1;
    inputs += T;
  }
  if (Y_.cols() != states || U_.cols() != inputs) {
    std::ostringstream os;
    os << "Y/U: trajectories need T+1 states and T inputs each; lengths give " << states
       << " states and " << inputs << " inputs, got " << Y_.cols() << " and " << U_.cols();
    throw InvalidArgument(os.str());
  }
  require_finite(Y_, "Y");
  require_finite(U_, "U");
  Index s0 = 0, u0 = 0;
  for (Index T : lengths) {
    for (Index k = 0; k + n_steps <= T; ++k) {
      state_col_.push_back(s0 + k);
      input_col_.push_back(u0 + k);
    }
    s0 += T + 1;
    u0 += T;
  }
  if (state_col_.empty()) {
    std::ostringstream os;
    os << "Y: no trajectory has the " << n_steps << " steps needed for one training window";
    throw InvalidArgument(os.str());
  }
}

template <class S>
void TrajectoryWindows<S>::gather(const Index* ids, Index n, std::vector<Mat>& X,
                                  std::vector<Mat>& Us) const {
  X.resize(static_cast<std::size_t>(n_steps_) + 1);
  Us.resize(static_cast<std::size_t>(n_steps_));
  for (int j = 0; j <= n_steps_; ++j) X[j].resize(Y_.rows(), n);
  for (int j = 0; j < n_steps_; ++j) Us[j].resize(U_.rows(), n);
  for (Index c = 0; c < n; ++c) {
    const Index w = ids[c];
    for (int j = 0; j <= n_steps_; ++j) X[j].col(c) = Y_.col(state_col_[w] + j);
    for (int j = 0; j < n_steps_; ++j) Us[j].col(c) = U_.col(input_col_[w] + j);
  }
}

template class TrajectoryWindows<float>;
template class TrajectoryWindows<double>;

}  // namespace softkoop::koopman::deep
