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
  const Index N = A.rows(), m = B_.cols();
  require_shape(B_, N, m, "B");
  require_shape(H, m * N, N, "H");
  require_shape(C_, C_.rows(), N, "C");
  require_finite(A, "A");
  require_finite(B_, "B");
  require_finite(H, "H");
  require_finite(C_, "C");
  AH_.resize((m + 1) * N, N);
  AH_.topRows(N) = A;
  AH_.bottomRows(m * N) = H;
}

void BilinearRollout::step(const double* z, const double* u, double* z_next) const {
  const Index N = n_state(), m = n_inputs();
  Eigen::Map<const VecX> zv(z, N);
  Eigen::Map<const VecX> uv(u, m);
  Eigen::Map<VecX> out(z_next, N);
  VecX w = AH_ * zv;
  out.noalias() = w.head(N) + B_ * uv;
  for (Index j = 0; j < m; ++j) out += uv[j] * w.segment((j + 1) * N, N);
}

void BilinearRollout::simulate(const double* z0, const double* U, Index T, double* Y) const {
  const Index N = n_state(), m = n_inputs(), p = n_outputs();
  VecX z = Eigen::Map<const VecX>(z0, N), w((m + 1) * N);
  Eigen::Map<VecX>(Y, p).noalias() = C_ * z;
  for (Index k = 0; k < T; ++k) {
    Eigen::Map<const VecX> uv(U + k * m, m);
    w.noalias() = AH_ * z;
    z.noalias() = w.head(N) + B_ * uv;
    for (Index j = 0; j < m; ++j) z += uv[j] * w.segment((j + 1) * N, N);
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
  parallel_for(static_cast<long>(batch), threads, [&](long b, int) {
    simulate(Z0 + b * N, U + b * T * m, T, Y + b * (T + 1) * p);
  });
}

}  // namespace softkoop::koopman
