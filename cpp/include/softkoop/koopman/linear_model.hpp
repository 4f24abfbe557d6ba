#pragma once
// Multi-step rollout of a lifted linear model z+ = A z + B u, y = C z (scaled coordinates).
// The rollout is the Koopman side of the thesis' Table 2.3 timing and the MPC predictor, so it
// avoids per-step allocation: B u_k is formed for a block of steps with one GEMM, the recursion
// is a fixed-size-free GEMV into preallocated buffers, and a selection C = [I 0] (EDMD) is
// applied as a copy instead of a product.

#include <vector>

#include "softkoop/common/types.hpp"

namespace softkoop::koopman {

class LinearRollout {
 public:
  /// A (N, N), B (N, m), C (p, N); validated (shapes, finiteness).
  LinearRollout(MatX A, MatX B, MatX C);

  Index n_state() const { return A_.rows(); }
  Index n_inputs() const { return B_.cols(); }
  Index n_outputs() const { return C_.rows(); }
  /// True if C picks state entries (each row a unit vector), applied as a gather.
  bool output_is_selection() const { return !select_.empty(); }

  /// One trajectory. z0 (N), U: T x m row-major (numpy (T, m)); Y: (T + 1) x p row-major.
  void simulate(const double* z0, const double* U, Index T, double* Y) const;

  /// Batch: Z0 (batch, N), U (batch, T, m), Y (batch, T + 1, p), all C-ordered. Items are
  /// independent and run on `threads` threads (<= 0: all cores); results do not depend on it.
  void simulate_batch(const double* Z0, const double* U, Index batch, Index T, double* Y,
                      int threads = 1) const;

  /// Final state after T steps (same recursion; for state-level checks).
  VecX final_state(const double* z0, const double* U, Index T) const;

 private:
  MatX A_, B_, C_;
  std::vector<Index> select_;
};

}  // namespace softkoop::koopman
