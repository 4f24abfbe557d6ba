// Primal-dual active-set strategy of DenseQP (Hintermüller, Ito & Kunisch 2002); see qp.hpp.
#include <algorithm>
#include <cmath>
#include <limits>

#include "softkoop/control/qp.hpp"

namespace softkoop::control {

bool DenseQP::solve_pdas(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper,
                         const std::vector<ActiveRow>& warm_start, QPResult& out) {
  const auto bound = [&](int row, int side) { return side > 0 ? upper[row] : lower[row]; };
  std::fill(pd_side_.begin(), pd_side_.end(), 0);
  for (const ActiveRow& a : warm_start) {
    if (a.row < 0 || a.row >= nc_ || (a.side != 1 && a.side != -1)) continue;
    if (std::isfinite(bound(a.row, a.side))) pd_side_[a.row] = static_cast<signed char>(a.side);
  }
  bool primal = false;
  // The block exchange may cycle when H is not an M-matrix (Hintermüller, Ito & Kunisch 2002,
  // §3). While the number of infeasible rows falls below its best value (or for kTries
  // iterations after it) the exchange goes on; otherwise the dual method takes over from the
  // best working set met so far, which is closer to the solution than the caller's warm start.
  constexpr int kTries = 3;
  int best = std::numeric_limits<int>::max(), tries = kTries;
  pd_best_ = pd_side_;
  for (int it = 0; it < settings_.pdas_max_iter; ++it) {
    ++out.iterations;
    pd_rows_.clear();
    for (Index i = 0; i < nc_; ++i)
      if (pd_side_[i]) pd_rows_.push_back(static_cast<int>(i));
    const int q = static_cast<int>(pd_rows_.size());
    if (q > n_) return false;  // more working rows than variables: dependent
    // The primal system is the smaller one when most variables sit on their bounds.
    primal = q > n_ - q;
    std::fill(col_row_.begin(), col_row_.end(), -1);
    for (int k = 0; k < q && primal; ++k) {
      const int c = simple_col_[pd_rows_[k]];
      if (c < 0 || col_row_[c] >= 0) primal = false;  // a general row, or two rows on one column
      else col_row_[c] = pd_rows_[k];
    }
    pd_lam_.setZero();
    if (primal) {
      // x_W on the bounds, H_FF x_F = −f_F − H_FW x_W, multipliers from H x + f + Gᵀλ = 0.
      pd_free_.clear();
      pd_x_.setZero();
      for (Index j = 0; j < n_; ++j) {
        const int r = col_row_[j];
        if (r >= 0) pd_x_[j] = bound(r, pd_side_[r]) / simple_val_[r];
        else pd_free_.push_back(static_cast<int>(j));
      }
      const int nf = static_cast<int>(pd_free_.size());
      if (nf > 0) {
        auto rhs = pd_rhs_.head(nf);
        pd_hx_.noalias() = H_ * pd_x_;
        auto M = pd_M_.topLeftCorner(nf, nf);
        for (int b = 0; b < nf; ++b) {
          for (int a = 0; a < nf; ++a) M(a, b) = H_(pd_free_[a], pd_free_[b]);
          rhs[b] = -f[pd_free_[b]] - pd_hx_[pd_free_[b]];
        }
        Eigen::Ref<MatX> Mref(M);
        Eigen::LLT<Eigen::Ref<MatX>> fact(Mref);
        if (fact.info() != Eigen::Success) return false;
        fact.solveInPlace(rhs);
        for (int a = 0; a < nf; ++a) pd_x_[pd_free_[a]] = rhs[a];
      }
      pd_hx_.noalias() = H_ * pd_x_;
      pd_hx_ += f;
      for (int k = 0; k < q; ++k) {
        const int r = pd_rows_[k];
        pd_lam_[r] = -pd_hx_[simple_col_[r]] / simple_val_[r];
      }
      gx_.noalias() = G_ * pd_x_;
    } else {
      // S_WW λ_W = G_W x_u − b_W; G x = G x_u − S_{:,W} λ_W.
      gx_ = gxu_;
      if (q > 0) {
        auto M = pd_M_.topLeftCorner(q, q);
        auto rhs = pd_rhs_.head(q);
        for (int b = 0; b < q; ++b) {
          for (int a = 0; a < q; ++a) M(a, b) = S_(pd_rows_[a], pd_rows_[b]);
          rhs[b] = gxu_[pd_rows_[b]] - bound(pd_rows_[b], pd_side_[pd_rows_[b]]);
        }
        Eigen::Ref<MatX> Mref(M);
        Eigen::LLT<Eigen::Ref<MatX>> fact(Mref);
        if (fact.info() != Eigen::Success) return false;
        // A tiny pivot is a working row (nearly) dependent on the others, as in ldl_append.
        for (int k = 0; k < q; ++k) {
          const double l = Mref(k, k);
          if (!(l * l > settings_.pivot_tol * S_(pd_rows_[k], pd_rows_[k]))) return false;
        }
        fact.solveInPlace(rhs);
        for (int k = 0; k < q; ++k) {
          pd_lam_[pd_rows_[k]] = rhs[k];
          gx_.noalias() -= S_.col(pd_rows_[k]) * rhs[k];
        }
      }
    }
    // Rows whose multiplier has the wrong sign leave W, violated rows enter it.
    int infeasible = 0;
    for (Index i = 0; i < nc_; ++i) {
      const int side = pd_side_[i];
      signed char next = 0;
      if (side) {
        if (side * pd_lam_[i] >= -settings_.dual_tol) next = static_cast<signed char>(side);
        else if (lower[i] == upper[i]) next = static_cast<signed char>(-side);  // equality row
      } else {
        const double vu = (gx_[i] - upper[i]) / row_norm_[i];
        const double vl = (lower[i] - gx_[i]) / row_norm_[i];
        if (vu > settings_.primal_tol) next = 1;
        else if (vl > settings_.primal_tol) next = -1;
      }
      pd_next_[i] = next;
      if (next != side) ++infeasible;
    }
    if (infeasible == 0) break;
    if (infeasible < best) {
      best = infeasible;
      tries = kTries;
      pd_best_ = pd_side_;
    } else if (tries-- <= 0) {
      return false;
    }
    if (it + 1 == settings_.pdas_max_iter) return false;
    std::swap(pd_side_, pd_next_);
  }
  if (settings_.pdas_max_iter < 1) return false;
  if (primal) {
    out.x = pd_x_;
  } else {
    out.x = xu_;
    for (const int r : pd_rows_) out.x.noalias() -= HinvGt_.col(r) * pd_lam_[r];
  }
  out.lambda = pd_lam_;
  out.active.clear();
  for (const int r : pd_rows_) out.active.push_back(ActiveRow{r, pd_side_[r]});
  out.status = QPStatus::Solved;
  finish(f, lower, upper, out);
  return true;
}

}  // namespace softkoop::control
