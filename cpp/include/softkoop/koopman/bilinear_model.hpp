#pragma once
// Rollouts of a lifted bilinear model (Bruder, Fu & Vasudevan, RA-L 2021, eq. 5)
//   z+ = A z + B u + sum_j u_j H_j z,   y = C z   (scaled coordinates).
// Only the rows R that are non-zero in some H_j take part in the bilinear term (a structured
// fit learns few rows: the delay shifts and the constant have none), so [A; H_1[R]; ...;
// H_m[R]] is stored as one ((N + m |R|), N) matrix and a step is one GEMV, w = [A; H[R]] z,
// followed by z+ = w_A + B u and z+[R] += sum_j u_j w_j: (N + m |R|) N + N m multiply-adds. A non-finite state stops the rollout with SimulationDiverged (the
// bilinear term can grow without bound outside the training range).

#include <vector>

#include "softkoop/common/types.hpp"

namespace softkoop::koopman {

class BilinearRollout {
 public:
  /// A (N, N), B (N, m), H ((m N), N) = [H_1; ...; H_m] stacked by rows, C (p, N); validated.
  BilinearRollout(const MatX& A, MatX B, const MatX& H, MatX C);

  Index n_state() const { return n_; }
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
  void advance(const VecX& z, const double* u, VecX& w, VecX& z_next) const;

  Index n_ = 0;
  std::vector<Index> rows_;  // R: rows with a non-zero bilinear coefficient
  MatX AH_;                  // (N + m |R|, N): [A; H_1[R]; ...; H_m[R]]
  MatX B_, C_;
};

}  // namespace softkoop::koopman
