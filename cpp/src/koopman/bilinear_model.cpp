#include "softkoop/koopman/bilinear_model.hpp"

#include <string>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/common/parallel.hpp"

namespace softkoop::koopman {

BilinearRollout::BilinearRollout(const MatX& A, MatX B, const MatX& H, MatX C)
    : B_(std::move(B)), C_(std::move(C)) {
  require_square(A, "A");
  require(A.rows() >= 1, "A: must be non-empty");
  n_ = A.rows();
  const Index N = n_, m = B_.cols();
  require_shape(B_, N, m, "B");
  require_shape(H, m * N, N, "H");
  require_shape(C_, C_.rows(), N, "C");
  require_finite(A, "A");
  require_finite(B_, "B");
  require_finite(H, "H");
  require_finite(C_, "C");
  for (Index r = 0; r < N; ++r) {
    bool used = false;
    for (Index j = 0; j < m && !used; ++j) used = (H.row(j * N + r).array() != 0.0).any();
    if (used) rows_.push_back(r);
  }
  const Index R = static_cast<Index>(rows_.size());
  AH_.resize(N + m * R, N);
  AH_.topRows(N) = A;
  for (Index j = 0; j < m; ++j)
    for (Index i = 0; i < R; ++i)
      AH_.row(N + j * R + i) = H.row(j * N + rows_[static_cast<size_t>(i)]);
}

void BilinearRollout::advance(const VecX& z, const double* u, VecX& w, VecX& z_next) const {
  const Index N = n_, m = n_inputs(), R = static_cast<Index>(rows_.size());
  w.noalias() = AH_ * z;
  z_next.noalias() = w.head(N) + B_ * Eigen::Map<const VecX>(u, m);
  for (Index j = 0; j < m; ++j) {
    const double uj = u[j];
    const double* wj = w.data() + N + j * R;
    for (Index i = 0; i < R; ++i) z_next[rows_[static_cast<size_t>(i)]] += uj * wj[i];
  }
}

void BilinearRollout::step(const double* z, const double* u, double* z_next) const {
  VecX zv = Eigen::Map<const VecX>(z, n_), w(AH_.rows()), out(n_);
  advance(zv, u, w, out);
  Eigen::Map<VecX>(z_next, n_) = out;
}

void BilinearRollout::simulate(const double* z0, const double* U, Index T, double* Y) const {
  const Index N = n_, m = n_inputs(), p = n_outputs();
  VecX z = Eigen::Map<const VecX>(z0, N), zn(N), w(AH_.rows());
  Eigen::Map<VecX>(Y, p).noalias() = C_ * z;
  for (Index k = 0; k < T; ++k) {
    advance(z, U + k * m, w, zn);
    z.swap(zn);
    if (!z.allFinite())
      throw SimulationDiverged("bilinear rollout diverged: non-finite lifted state at step " +
                                   std::to_string(k + 1) +
                                   " (the inputs leave the model's stable range)",
                               static_cast<long>(k + 1), 0.0, -1);
    Eigen::Map<VecX>(Y + (k + 1) * p, p).noalias() = C_ * z;
  }
}

void BilinearRollout::simulate_batch(const double* Z0, const double* U, Index batch, Index T,
                                     double* Y, int threads) const {
  const Index N = n_state(), m = n_inputs(), p = n_outputs();
  parallel_for(static_cast<long>(batch), threads,
               [&](long b, int) { simulate(Z0 + b * N, U + b * T * m, T, Y + b * (T + 1) * p); });
}

}  // namespace softkoop::koopman
