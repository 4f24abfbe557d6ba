#pragma once
// Rollouts of a lifted bilinear model (Bruder, Fu & Vasudevan, RA-L 2021, eq. 5)
//   z+ = A z + B u + sum_j u_j H_j z,   y = C z   (scaled coordinates).
// [A; H_1; ...; H_m] is stored as one ((m + 1) N, N) matrix so that a step is one GEMV,
// w = [A; H] z, followed by z+ = w_0 + B u + sum_j u_j w_j: (m + 1) N^2 + N m multiply-adds
// and no allocation. A non-finite state stops the rollout with SimulationDiverged (the
// bilinear term can grow without bound outside the training range).

#include "softkoop/common/types.hpp"

namespace softkoop::koopman {

class BilinearRollout {
 public:
  /// A (N, N), B (N, m), H ((m N), N) = [H_1; ...; H_m] stacked by rows, C (p, N); validated.
  BilinearRollout(const MatX& A, MatX B, const MatX& H, MatX C);

  Index n_state() const { return B_.rows(); }
  Index n_inputs() const { return B_.cols(); }
  Index n_outputs() const { return C_.rows(); }

  /// One step z_next = A z + B u + sum_j u_j H_j z; z, z_next (N) must not alias, u (m).
  void step(const double* z, const double* u, double* z_next) const;

  /// One trajectory: z0 (N), U (T, m) row-major -> Y (T + 1, p) row-major.
  void simulate(const double* z0, const double* U, Index T, double* Y) const;

  /// Batch: Z0 (batch, N), U (batch, T, m), Y (batch, T + 1, p), C-ordered; items run on
  /// `threads` threads (results do not depend on the count).
  void simulate_batch(const double* Z0, const double* U, Index batch, Index T, double* Y,
                      int threads = 1) const;

 private:
  MatX AH_;  // ((m + 1) N, N): [A; H_1; ...; H_m]
  MatX B_, C_;
};

}  // namespace softkoop::koopman
