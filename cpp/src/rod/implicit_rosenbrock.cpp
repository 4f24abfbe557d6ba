// Linearly implicit two-stage Rosenbrock-W step of a lone rod (ImplicitOptions::RosenbrockW,
// docs/implicit.md "Rosenbrock-W"). The method is ROS2 (Verwer, Spee, Blom & Hundsdorfer 1999,
// SIAM J. Sci. Comput. 20, eq. 2.4) on the first-order system y' = F(y), y = (q, p) with
// q = (x, rotation) and p = (v, ω):
//   (I − γhW) k₁ = F(yₙ),   (I − γhW) k₂ = F(yₙ + h k₁) − 2 k₁,   yₙ₊₁ = yₙ + h (3/2 k₁ + 1/2 k₂)
// with γ = 1 + 1/√2: second order for any matrix W (a W-method), L-stable when W is the
// Jacobian. W = [[0, I], [A_x, A_v]] with A_x = ∂a/∂q, A_v = ∂a/∂p (a the accelerations),
// so the q rows eliminate exactly: k_q = r_q + γh k_p and
//   (I − γh A_v − γ²h² A_x) k_p = r_p + γh A_x r_q,
// a banded system of the midpoint stepper's layout, bandwidth and scaling. Rotations follow the
// midpoint stepper: the q part of an element is a rotation vector in the local frame, applied as
// Q = R(h·k_q)·Q₀ (a Lie-group Runge–Kutta step; at order 2 no dexp correction is needed).
// Error control: ŷ = yₙ + h k₁ is ROS2's embedded first-order solution for any W, so
// (I − γhW)⁻¹ (yₙ₊₁ − ŷ) = (I − γhW)⁻¹ h/2 (k₁ + k₂) estimates the step's error (filtered by
// the step's matrix: ŷ alone is not L-stable); a stale matrix far from the Jacobian shows there
// (the stiff modes are no longer damped) long before the state diverges. A step whose
// estimate is above 1 is redone with a fresh matrix, then with half the step.
#include <cmath>
#include <sstream>

#include "softkoop/common/errors.hpp"
#include "softkoop/rod/implicit_stage_rotation.hpp"
#include "softkoop/rod/implicit.hpp"

namespace softkoop::rod {

namespace {
constexpr double kGamma = 1.0 + 0.70710678118654752440;  // 1 + 1/√2
}  // namespace

void ImplicitMidpoint::place_displaced(const double* dq_all, const double* dp_all, double t) {
  for (const Block& b : blocks_) {
    Rod& rod = sys_.rods()[b.rod];
    const double* dq = dq_all + b.off;
    const double* dp = dp_all + b.off;
    for (int i = 0; i < b.nn; ++i)
      for (int c = 0; c < 3; ++c) {
        rod.position(c, i) = b.x0(c, i) + dq[6 * i + c];
        rod.velocity(c, i) = b.v0(c, i) + dp[6 * i + c];
      }
    // Q = R(dq_k)·Q₀ for all elements at once (rotate_stage, from the rotation vectors
    // gathered into the rod's row layout)
    double* u = stage_scratch_.data();
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < b.ne; ++k) {
        u[c * b.ne + k] = dq[6 * k + 3 + c];
        rod.omega(c, k) = b.w0(c, k) + dp[6 * k + 3 + c];
      }
    rotate_stage(b.q0.data(), u, b.ne, 1.0, rod.director.data(), u + 3 * b.ne);
  }
  for (const auto& [r, bc] : sys_.constraints()) {
    Rod& rod = sys_.rods()[r];
    bc->constrain_values(rod, t);
    bc->constrain_rates(rod, t);
  }
}

void ImplicitMidpoint::accelerations_at(const double* dq, const double* dp, double t, double* a) {
  ++stats_.residuals;
  place_displaced(dq, dp, t);
  accelerations(t, a);
  for (int j = 0; j < n_; ++j)
    if (fixed_[j]) a[j] = 0.0;
}

void ImplicitMidpoint::rosenbrock_matrix(double h) {
  // Coloured forward differences of a in q and in p (kColours + kColours + 1 evaluations).
  if (jac_.size() != n_) jac_.resize(n_, kHalfBand, kHalfBand);
  if (ax_.size() != n_) ax_.resize(n_, kHalfBand, kHalfBand);
  ++stats_.jacobians;
  std::fill(dq_.begin(), dq_.end(), 0.0);
  std::fill(dp_.begin(), dp_.end(), 0.0);
  const double t = sys_.time();
  accelerations_at(dq_.data(), dp_.data(), t, rm_.data());
  const double c1 = kGamma * h, c2 = kGamma * kGamma * h * h;
  for (int part = 0; part < 2; ++part) {  // 0: q (A_x), 1: p (A_v)
    std::vector<double>& d = part == 0 ? dq_ : dp_;
    for (int colour = 0; colour < std::min(kColours, n_); ++colour) {
      for (int j = colour; j < n_; j += kColours) d[j] = kFdStep;
      accelerations_at(dq_.data(), dp_.data(), t, rp_.data());
      for (int j = colour; j < n_; j += kColours) {
        d[j] = 0.0;
        const int lo = std::max(0, j - kHalfBand), hi = std::min(n_ - 1, j + kHalfBand);
        for (int i = lo; i <= hi; ++i) {
          const double g = (rp_[i] - rm_[i]) / kFdStep;
          if (part == 0) {
            ax_.at(i, j) = g;
            jac_.at(i, j) = (i == j ? 1.0 : 0.0) - c2 * g;
          } else {
            jac_.at(i, j) -= c1 * g;
          }
        }
      }
    }
  }
  equilibrate();
  jac_valid_ = factor();
  jac_h_ = h;
  since_refresh_ = 0;
  if (!jac_valid_) {
    std::ostringstream os;
    os << "integrator='rosenbrock': the step matrix is singular or not finite at t = "
       << sys_.time() << " s; the state may have diverged: lower dt";
    throw SimulationDiverged(os.str(), sys_.step_count(), sys_.time(), 0);
  }
}

double ImplicitMidpoint::rosenbrock_step(double h) {
  if (!jac_valid_ || std::abs(jac_h_ - h) > 1e-9 * h || since_refresh_ >= opt_.rosenbrock_refresh)
    rosenbrock_matrix(h);
  ++since_refresh_;
  const double t = sys_.time();
  // k_p = M⁻¹ (r_p + γh A_x r_q), k_q = r_q + γh k_p, on the equilibrated factor
  auto stage = [&](std::vector<double>& kq, std::vector<double>& kp) {
    for (int i = 0; i < n_; ++i) {
      double s = 0.0;
      for (int j = std::max(0, i - kHalfBand); j <= std::min(n_ - 1, i + kHalfBand); ++j)
        s += ax_.at(i, j) * rq_[j];
      kp[i] = row_scale_[i] * (ra_[i] + kGamma * h * s);
    }
    solve(kp.data());
    for (int i = 0; i < n_; ++i) {
      kp[i] = fixed_[i] ? 0.0 : kp[i] * col_scale_[i];
      kq[i] = fixed_[i] ? 0.0 : rq_[i] + kGamma * h * kp[i];
    }
  };
  // stage 1 at yₙ: r_q = (v₀, ω₀), r_p = a(yₙ)
  for (const Block& b : blocks_) {
    for (int i = 0; i < b.nn; ++i)
      for (int c = 0; c < 3; ++c) rq_[b.off + 6 * i + c] = b.v0(c, i);
    for (int k = 0; k < b.ne; ++k)
      for (int c = 0; c < 3; ++c) rq_[b.off + 6 * k + 3 + c] = b.w0(c, k);
  }
  for (int j = 0; j < n_; ++j)
    if (fixed_[j]) rq_[j] = 0.0;
  std::fill(dq_.begin(), dq_.end(), 0.0);
  std::fill(dp_.begin(), dp_.end(), 0.0);
  accelerations_at(dq_.data(), dp_.data(), t, ra_.data());
  stage(kq1_, kp1_);
  // stage 2 at yₙ + h k₁: r = F(yₙ + h k₁) − 2 k₁
  for (int j = 0; j < n_; ++j) {
    dq_[j] = h * kq1_[j];
    dp_[j] = h * kp1_[j];
  }
  accelerations_at(dq_.data(), dp_.data(), t + h, ra_.data());
  for (int j = 0; j < n_; ++j) {
    rq_[j] = fixed_[j] ? 0.0 : rq_[j] + h * kp1_[j] - 2.0 * kq1_[j];
    ra_[j] -= 2.0 * kp1_[j];
  }
  stage(kq2_, kp2_);
  double worst = 0.0;
  for (int j = 0; j < n_; ++j) {
    dq_[j] = h * (1.5 * kq1_[j] + 0.5 * kq2_[j]);
    dp_[j] = h * (1.5 * kp1_[j] + 0.5 * kp2_[j]);
    if (!std::isfinite(dq_[j]) || !std::isfinite(dp_[j])) worst = INFINITY;
  }
  if (!(worst < INFINITY)) {
    std::ostringstream os;
    os << "integrator='rosenbrock': the step at t = " << t
       << " s produced a non-finite state; the rod diverged: lower dt";
    throw SimulationDiverged(os.str(), sys_.step_count(), t, 0);
  }
  // Error estimate: yₙ₊₁ − (yₙ + h k₁) = h/2 (k₁ + k₂), filtered by (I − γhW)⁻¹ (one more
  // solve) so that the stiff modes W damps do not count (the embedded first-order solution is
  // not L-stable; Shampine's filter, Hairer & Wanner IV.8), weighted RMS over the free entries.
  // Node entries (j − off) mod 6 < 3 are position / velocity, the others rotation increment /
  // angular velocity (the rotation increment has no absolute value: atol only).
  for (int j = 0; j < n_; ++j) {
    rq_[j] = fixed_[j] ? 0.0 : 0.5 * h * (kq1_[j] + kq2_[j]);
    ra_[j] = 0.5 * h * (kp1_[j] + kp2_[j]);
  }
  stage(kq2_, kp2_);  // kq2_, kp2_: the filtered estimate
  double sum = 0.0;
  int count = 0;
  const double aq = opt_.rosenbrock_atol_q, ap = opt_.rosenbrock_atol_p, rt = opt_.rosenbrock_rtol;
  for (const Block& b : blocks_)
    for (int j = b.off; j < b.off + 6 * b.ne + 3; ++j) {
      if (fixed_[j]) continue;
      const int local = j - b.off, c = local % 6;
      const bool node = c < 3;
      const int i = local / 6;
      const double y0 = node ? b.v0(c, i) : b.w0(c - 3, i);
      const double sp = ap + rt * std::max(std::abs(y0), std::abs(y0 + dp_[j]));
      const double sq =
          node ? aq + rt * std::max(std::abs(b.x0(c, i)), std::abs(b.x0(c, i) + dq_[j])) : aq;
      const double eq = kq2_[j] / sq;
      const double ep = kp2_[j] / sp;
      sum += eq * eq + ep * ep;
      count += 2;
    }
  const double err = count > 0 ? std::sqrt(sum / count) : 0.0;
  // end state (constraints at t + h); the workspace is refreshed by the next evaluation
  if (err <= 1.0) place_displaced(dq_.data(), dp_.data(), t + h);
  return err;
}

void ImplicitMidpoint::rosenbrock_advance(double span, double dt) {
  for (auto* v : {&kq1_, &kp1_, &kq2_, &kp2_, &rq_, &ra_, &dq_, &dp_})
    if (static_cast<int>(v->size()) != n_) v->assign(n_, 0.0);
  if (!(h_ > 0) || h_ > dt) h_ = dt;
  const double t_end = sys_.time() + span;
  const double h_min = dt * opt_.min_dt_fraction;
  double remaining = span;
  while (remaining > 1e-9 * dt) {
    double h = std::min(h_, remaining);
    if (remaining - h < 1e-9 * dt) h = remaining;  // no sliver step at the end
    set_base();
    const double err = rosenbrock_step(h);
    if (!std::isfinite(err)) {  // a smaller step cannot repair it: raise now, not at h_min
      restore_base();
      std::ostringstream os;
      os << "integrator='rosenbrock': non-finite error estimate of the step on rod 0";
      if (!sys_.rod_name(0).empty()) os << " ('" << sys_.rod_name(0) << "')";
      os << " at t = " << sys_.time() << " s (step " << h
         << " s); the state has diverged (check the initial state and the forcing magnitudes, "
            "or lower dt) or rosenbrock_atol_q / rosenbrock_atol_p are too small for the norm";
      throw SimulationDiverged(os.str(), sys_.step_count(), sys_.time(), 0);
    }
    if (err <= 1.0) {
      stats_.max_error = std::max(stats_.max_error, err);
      remaining -= h;
      accept_step(h, dt, t_end - remaining);
      continue;
    }
    ++stats_.rejected;
    restore_base();
    if (since_refresh_ > 1) {  // the matrix was not made at this state: redo with a fresh one
      jac_valid_ = false;
      continue;
    }
    h_ = 0.5 * h;
    since_shrink_ = 0;
    if (h_ < h_min) {
      std::ostringstream os;
      os << "integrator='rosenbrock': the error estimate of the step on rod 0";
      if (!sys_.rod_name(0).empty()) os << " ('" << sys_.rod_name(0) << "')";
      os << " at t = " << sys_.time() << " s is " << err
         << " (> 1, weighted RMS) even with a fresh matrix and the minimum step " << h_min
         << " s; the state may have diverged: check the forcing magnitudes, or lower dt";
      throw SimulationDiverged(os.str(), sys_.step_count(), sys_.time(), 0);
    }
  }
  sys_.set_time(t_end);
}

}  // namespace softkoop::rod
