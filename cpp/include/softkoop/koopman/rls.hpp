#pragma once
// Online EDMD by recursive least squares (docs/theory/koopman.md §3 "Online EDMD"; the
// thesis' future work). Only the learned rows of [A B] are estimated (the structured shift and
// constant rows stay exact), all sharing one inverse Gram P = (sum rho^(t-k) v_k v_k^T + ...)^-1.
//
// Update with forgetting factor rho in (0, 1] (Sherman-Morrison, O(n^2 + r n) per sample):
//     g = P v / (rho + v^T P v),  Theta += (w - Theta v) g^T,  P = (P - g v^T P) / rho
// With rho = 1 the estimate after any sequence of samples equals the batch solution of the same
// samples (plus whatever initialisation: a batch fit, or the Tikhonov prior P0 = I / alpha).
// Sliding window of W samples (rho = 1): each new sample is added and the sample W steps older
// is removed by the matching downdate, so the estimate equals the batch fit on the window.

#include <deque>
#include <vector>

#include "softkoop/common/types.hpp"
#include "softkoop/koopman/edmd.hpp"

namespace softkoop::koopman {

/// Multi-output RLS: Theta (r x n) minimises sum_k rho^(t-k) || w_k - Theta v_k ||^2 (+ prior).
class RecursiveLeastSquares {
 public:
  /// forgetting in (0, 1]; window = 0 for no window (window > 0 requires forgetting == 1).
  RecursiveLeastSquares(Index n_regressors, Index n_targets, double forgetting = 1.0,
                        Index window = 0);

  /// Start from Theta0 (r x n) and inverse Gram P0 (n x n, symmetric positive definite).
  void reset(CRef<MatX> theta0, CRef<MatX> P0);
  /// Start from the Tikhonov prior: Theta = 0, P = I / alpha (alpha > 0).
  void reset_prior(double alpha);

  /// Add one sample v (n), w (r).
  void update(CRef<VecX> v, CRef<VecX> w);

  const MatX& theta() const { return theta_; }
  const MatX& inverse_gram() const { return P_; }
  double forgetting() const { return rho_; }
  Index window() const { return window_; }
  long n_updates() const { return n_updates_; }

 private:
  void add(const VecX& v, const VecX& w, double rho);
  void remove(const VecX& v, const VecX& w);

  Index n_, r_;
  double rho_;
  Index window_;
  MatX theta_, P_;
  VecX Pv_, e_;
  std::deque<std::pair<VecX, VecX>> buffer_;
  long n_updates_ = 0;
};

/// EDMD identification that keeps learning: a batch (or prior) start, then partial fits.
class OnlineEdmd {
 public:
  OnlineEdmd(Dictionary dict, bool structured, double alpha, double forgetting, Index window);

  /// Batch initialisation from trajectories: Theta = H (G + alpha I)^-1, P = (G + alpha I)^-1.
  /// Not available with a window (use reset_prior + partial_fit so the window holds the samples).
  void fit(const std::vector<Trajectory>& trajs);
  /// Start from the prior Theta = 0 on the learned rows, P = I / alpha.
  void reset_prior();
  /// Stream every snapshot pair of the trajectories through the RLS update, in order.
  void partial_fit(const std::vector<Trajectory>& trajs);

  /// Current A (N x N), B (N x m) with the structural rows filled in.
  MatX A() const;
  MatX B() const;
  const Dictionary& dictionary() const { return dict_; }
  const RecursiveLeastSquares& rls() const { return rls_; }
  const std::vector<Index>& learned_rows() const { return rows_; }

 private:
  Dictionary dict_;
  bool structured_;
  double alpha_;
  std::vector<Index> rows_;
  MatX A0_, B0_;
  RecursiveLeastSquares rls_;
};

}  // namespace softkoop::koopman
