#pragma once
// Multi-step rollout of a lifted linear model z+ = A z + B u, y = C z (scaled coordinates).
// The rollout is the Koopman side of the thesis' Table 2.3 timing and the MPC predictor, so it
// avoids per-step allocation: B u_k is formed for a block of steps with one GEMM, the recursion
// is a fixed-size-free GEMV into preallocated buffers, and a selection C = [I 0] (EDMD) is
// applied as a copy instead of a product. Rows of [A B] that are unit vectors (the structured
// EDMD's delay-shift rows y_{k-1} <- y_k, u_{k-1} <- u_k and the constant row: 29 of 47 rows
// for the thesis arm) are applied as copies too, so the products only run over learned rows.

#include <vector>

#include "softkoop/common/types.hpp"
#include "softkoop/detail/koopman_dense_rows.hpp"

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
  /// Number of rows of [A B] that are unit vectors and applied as copies.
  Index n_copy_rows() const { return static_cast<Index>(copy_dst_.size()); }

  /// One trajectory. z0 (N), U: T x m row-major (numpy (T, m)); Y: (T + 1) x p row-major.
  void simulate(const double* z0, const double* U, Index T, double* Y) const;

  /// Batch: Z0 (batch, N), U (batch, T, m), Y (batch, T + 1, p), all C-ordered. Items are
  /// independent and run on `threads` threads (<= 0: all cores); results do not depend on it.
  void simulate_batch(const double* Z0, const double* U, Index batch, Index T, double* Y,
                      int threads = 1) const;

  /// One step z_next = A z + B u (no allocation; z_next must not alias z). z, z_next (N), u (m).
  /// The lean path for step-by-step use (closed loop, Table 2.3 at T = 1).
  void step(const double* z, const double* u, double* z_next) const;

  /// Final state after T steps (same recursion; for state-level checks).
  VecX final_state(const double* z0, const double* U, Index T) const;

 private:
  void write_output(const double* z, double* y) const;  // y (p) = C z, gather if a selection
  // z_next = A z + B u given the learned rows' products `dense` (n_dense) already formed:
  // scatters them (unless they are the prefix of z_next) and fills the copy rows.
  void finish_step(const double* z, const double* u, const double* dense, double* z_next) const;
  // work (n_dense) is scratch for a non-prefix dense-row set; unused otherwise.
  void advance(const double* z, const double* u, double* z_next, double* work) const;

  MatX A_, B_, C_;
  std::vector<Index> select_;
  std::vector<Index> dense_;                // rows of [A B] formed by products
  std::vector<Index> copy_dst_, copy_src_;  // row copy_dst_[c] = [z; u][copy_src_[c]]
  bool dense_prefix_ = true;                // dense_ == 0, 1, ..., n_dense - 1
  DenseRows dense_rows_;                    // the dense rows of [A B], packed per ISA
};

}  // namespace softkoop::koopman
