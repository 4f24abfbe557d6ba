// The rate-based convergence test of the implicit midpoint's Newton iteration
// (implicit_convergence.hpp).
#include "softkoop/rod/implicit_convergence.hpp"

#include <algorithm>
#include <cmath>

#include "softkoop/common/checks.hpp"

namespace softkoop::rod {

NewtonConvergence::NewtonConvergence(double eta_floor, int max_iterations)
    : eta_floor_(eta_floor), max_iterations_(max_iterations) {
  require(eta_floor > 0 && eta_floor < 1, "NewtonConvergence: eta_floor must be in (0, 1)");
  require(max_iterations >= 1, "NewtonConvergence: max_iterations must be >= 1");
}

void NewtonConvergence::start() {
  iterations_ = 0;
  previous_ = 0.0;
  rate_ = 0.0;
  last_ratio_ = 0.0;
  predicted_ = 0;
}

NewtonConvergence::Verdict NewtonConvergence::judge(double norm, int allowance) {
  const int k = iterations_++;
  predicted_ = 0;
  if (!std::isfinite(norm)) return Verdict::Failed;
  double eta;
  if (k == 0) {
    rate_ = 0.0;
    eta = std::pow(std::max(eta_, eta_floor_), 0.8);
  } else {
    // Radau5's smoothing: from the second rate on, the geometric mean of the last two ratios
    // (the ratios of a max norm alternate as different components lead it)
    const double ratio = norm / previous_;
    rate_ = k == 1 ? ratio : std::sqrt(ratio * last_ratio_);
    last_ratio_ = ratio;
    // No contraction: failure, unless the update is already within tolerance (the round-off
    // floor of the updates, where the rate is noise).
    if (rate_ >= 1.0) return norm <= 1.0 ? Verdict::Converged : Verdict::Failed;
    eta = rate_ / (1.0 - rate_);
    eta_ = eta;
  }
  const double left = std::max(eta_floor_, eta) * norm;  // the error estimate, in tolerances
  if (left <= 1.0) return Verdict::Converged;
  previous_ = norm;
  if (k == 0) return iterations_ >= max_iterations_ ? Verdict::Failed : Verdict::Continue;
  // rate_ > 0 here (left > 1 needs norm > 0): the r more iterations the rate predicts
  const double need = std::ceil(std::log(left) / -std::log(rate_));
  predicted_ = need < 1e9 ? static_cast<int>(need) : 1000000000;
  if (predicted_ > allowance || iterations_ + predicted_ > max_iterations_) return Verdict::Failed;
  return Verdict::Continue;
}

}  // namespace softkoop::rod
