#pragma once
// The convergence test of the implicit midpoint's simplified Newton iteration (docs/implicit.md,
// "Stopping test"): Hairer & Wanner, Solving Ordinary Differential Equations II, §IV.8, the
// test of their Radau5. A simplified Newton iteration with a fixed matrix contracts linearly,
// ‖δ_{k+1}‖ ≈ θ·‖δ_k‖, so the error left after the update δ_k is about η_k·‖δ_k‖ with
// η_k = θ_k/(1 − θ_k), θ_k the observed rate: ‖δ_1‖/‖δ_0‖ after the second update, then the
// geometric mean of the last two ratios, sqrt(‖δ_k‖/‖δ_{k−2}‖), as Radau5 takes it (the ratios
// of a max norm alternate as different components lead it). The iteration
//   - stops (converged) when max(η_floor, η_k)·‖δ_k‖ <= 1 (norms in tolerances);
//   - fails when θ_k >= 1 (it does not contract), or when the rate predicts that the error will
//     not reach the tolerance within the iterations the caller allows: the r more iterations
//     it needs, the smallest r with θ_k^r·η_k·‖δ_k‖ <= 1, exceed that allowance.
// The failure is decided on the observed rate rather than on a fixed iteration count: a
// slowly but steadily contracting iteration is carried on, a hopeless one is stopped early.

namespace softkoop::rod {

class NewtonConvergence {
 public:
  enum class Verdict { Continue, Converged, Failed };

  /// eta_floor: the smallest η the test assumes (an update larger than 1/eta_floor tolerances
  /// is never accepted on an estimate). max_iterations: the hard cap of one attempt (>= 1).
  NewtonConvergence(double eta_floor, int max_iterations);

  /// Begin an attempt. The η of the last contracting iteration of earlier attempts is kept:
  /// the first update of an attempt, which has no rate of its own, is judged with it relaxed
  /// towards 1 (η^0.8, as Radau5 does), so that an attempt can end after one iteration.
  void start();
  /// Judge the update norm `norm` (max_j |δ_j| / tolerance_j; NaN or inf is a failure) of the
  /// next iteration. `allowance`: how many more iterations the caller will pay for after this
  /// one (the predicted need r is compared with it; the hard cap applies as well).
  Verdict judge(double norm, int allowance);

  int iterations() const { return iterations_; }
  /// θ of the last iteration (0 after the first of an attempt; smoothed as above).
  double rate() const { return rate_; }
  /// The r of the last Failed or Continue verdict after a rate was observed (0 otherwise).
  int predicted_iterations() const { return predicted_; }
  /// η used for the first update of the next attempt (before the relaxation).
  double eta() const { return eta_; }

 private:
  double eta_floor_;
  int max_iterations_;
  int iterations_ = 0;
  double previous_ = 0.0;
  double rate_ = 0.0;
  double last_ratio_ = 0.0;
  double eta_ = 1.0;
  int predicted_ = 0;
};

}  // namespace softkoop::rod
