// Dual active-set QP on a cached Cholesky factor; see qp.hpp for the method.
#include "softkoop/control/qp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::control {

const char* to_string(QPStatus s) {
  switch (s) {
    case QPStatus::Solved: return "solved";
    case QPStatus::Infeasible: return "infeasible";
    case QPStatus::IterationLimit: return "iteration_limit";
  }
  return "unknown";
}

DenseQP::DenseQP(CRef<MatX> H, const SparseRows& G, QPSettings settings)
    : settings_(settings), H_(H), G_(G) {
  init();
}

DenseQP::DenseQP(CRef<MatX> H, CRef<MatX> G, QPSettings settings)
    : settings_(settings), H_(H), G_(G.sparseView(0.0, 0.0)) {
  init();
}

void DenseQP::init() {
  require_square(H_, "H");
  require_finite(H_, "H");
  n_ = H_.rows();
  require(n_ > 0, "H: must be at least 1 x 1");
  const double scale = std::max(1.0, H_.cwiseAbs().maxCoeff());
  const double asym = (H_ - H_.transpose()).cwiseAbs().maxCoeff();
  if (asym > 1e-10 * scale) {
    std::ostringstream os;
    os << "H: matrix is not symmetric (max |H - H^T| = " << asym << ")";
    throw InvalidArgument(os.str());
  }
  if (G_.cols() != n_) {
    std::ostringstream os;
    os << "G: expected " << n_ << " columns to match H, got " << G_.cols();
    throw InvalidArgument(os.str());
  }
  for (Index k = 0; k < G_.nonZeros(); ++k)
    require(std::isfinite(G_.valuePtr()[k]), "G: contains NaN or inf");
  llt_.compute(H_);
  if (llt_.info() != Eigen::Success)
    throw NotPositiveDefinite("H: matrix is not positive definite (Cholesky failed)");
  nc_ = G_.rows();

  // M = L⁻¹ Gᵀ, S = Mᵀ M = G H⁻¹ Gᵀ, H⁻¹ Gᵀ = L⁻ᵀ M.
  MatX M = MatX(G_.transpose());
  llt_.matrixL().solveInPlace(M);
  S_.setZero(nc_, nc_);
  if (nc_ > 0) {
    S_.selfadjointView<Eigen::Lower>().rankUpdate(M.transpose());
    S_.triangularView<Eigen::StrictlyUpper>() = S_.transpose();
  }
  HinvGt_ = std::move(M);
  llt_.matrixU().solveInPlace(HinvGt_);
  row_norm_.resize(nc_);
  for (Index i = 0; i < nc_; ++i) {
    const double r = G_.row(i).norm();
    row_norm_[i] = r > 0 ? r : 1.0;
  }

  const Index maxw = std::max<Index>(1, std::min(n_, nc_));
  ws_row_.assign(maxw, 0);
  ws_side_.assign(maxw, 0);
  in_ws_.assign(nc_, 0);
  L_.setZero(maxw, maxw);
  D_.setZero(maxw);
  lam_.setZero(maxw);
  lam_star_.setZero(maxw);
  rhs_.setZero(maxw);
  tmp_.setZero(maxw);
  gxu_.setZero(nc_);
  gx_.setZero(nc_);
  xu_.setZero(n_);

  // A row with one nonzero bounds one variable: the primal-dual method can fix it directly.
  simple_col_.assign(nc_, -1);
  simple_val_.setZero(nc_);
  for (Index i = 0; i < nc_; ++i) {
    int count = 0;
    for (SparseRows::InnerIterator it(G_, i); it; ++it) {
      if (it.value() == 0.0) continue;
      ++count;
      simple_col_[i] = static_cast<int>(it.col());
      simple_val_[i] = it.value();
    }
    if (count != 1) simple_col_[i] = -1;
  }
  pd_side_.assign(nc_, 0);
  pd_next_.assign(nc_, 0);
  pd_best_.assign(nc_, 0);
  col_row_.assign(n_, -1);
  pd_rows_.reserve(nc_);
  pd_free_.reserve(n_);
  pd_lam_.setZero(nc_);
  pd_x_.setZero(n_);
  pd_hx_.setZero(n_);
  pd_rhs_.setZero(std::max(n_, nc_));
  pd_M_.setZero(n_, n_);
}

VecX DenseQP::unconstrained(CRef<VecX> f) const {
  require_shape(f, n_, 1, "f");
  return -llt_.solve(f);
}

bool DenseQP::ldl_append(int row) {
  const int q = q_;
  const double scc = S_(row, row);
  if (q >= L_.rows() || !(scc > 0)) return false;
  for (int k = 0; k < q; ++k) tmp_[k] = S_(ws_row_[k], row);
  if (q > 0) {
    auto w = tmp_.head(q);
    L_.topLeftCorner(q, q).triangularView<Eigen::UnitLower>().solveInPlace(w);
  }
  double d = scc;
  for (int k = 0; k < q; ++k) d -= tmp_[k] * tmp_[k] / D_[k];
  // The Schur complement of the new row is its squared distance (in the H⁻¹ metric) from the
  // span of the working rows; a tiny value means the row is linearly dependent on them.
  if (!(d > settings_.pivot_tol * scc)) return false;
  for (int k = 0; k < q; ++k) L_(q, k) = tmp_[k] / D_[k];
  L_(q, q) = 1.0;
  D_[q] = d;
  ws_row_[q] = row;
  in_ws_[row] = 1;
  ++q_;
  return true;
}

void DenseQP::ldl_remove(int pos) {
  const int q = q_;
  const int m = q - pos - 1;
  // The removed row's column of L (below the diagonal) scaled by its pivot re-enters the
  // trailing block as a rank-one term: L₂₂D₂₂L₂₂ᵀ + D_pos z zᵀ.
  for (int r = 0; r < m; ++r) rhs_[r] = L_(pos + 1 + r, pos);
  double alpha = D_[pos];
  in_ws_[ws_row_[pos]] = 0;
  for (int r = pos + 1; r < q; ++r) {
    for (int c = 0; c < pos; ++c) L_(r - 1, c) = L_(r, c);
    for (int c = pos + 1; c < r; ++c) L_(r - 1, c - 1) = L_(r, c);
    L_(r - 1, r - 1) = 1.0;
    D_[r - 1] = D_[r];
    ws_row_[r - 1] = ws_row_[r];
    ws_side_[r - 1] = ws_side_[r];
    lam_[r - 1] = lam_[r];
  }
  --q_;
  for (int c = 0; c < q_; ++c) L_(q_, c) = 0.0;
  // Rank-one update of LDLᵀ (Gill, Golub, Murray & Saunders 1974, method C1); alpha > 0.
  for (int j = 0; j < m; ++j) {
    const int J = pos + j;
    const double p = rhs_[j];
    const double dbar = D_[J] + alpha * p * p;
    const double beta = p * alpha / dbar;
    alpha = D_[J] * alpha / dbar;
    D_[J] = dbar;
    for (int r = j + 1; r < m; ++r) {
      const int R = pos + r;
      rhs_[r] -= p * L_(R, J);
      L_(R, J) += beta * rhs_[r];
    }
  }
}

void DenseQP::ldl_solve(Eigen::Ref<VecX> rhs) const {
  const int q = q_;
  if (q == 0) return;
  const auto Lq = L_.topLeftCorner(q, q);
  Lq.triangularView<Eigen::UnitLower>().solveInPlace(rhs);
  rhs.array() /= D_.head(q).array();
  Lq.transpose().triangularView<Eigen::UnitUpper>().solveInPlace(rhs);
}

QPResult DenseQP::solve(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper,
                        const std::vector<ActiveRow>& warm_start) {
  QPResult out;
  solve_into(f, lower, upper, warm_start, out);
  return out;
}

void DenseQP::solve_into(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper,
                         const std::vector<ActiveRow>& warm_start, QPResult& out) {
  require_shape(f, n_, 1, "f");
  require_shape(lower, nc_, 1, "lower");
  require_shape(upper, nc_, 1, "upper");
  require_finite(f, "f");
  for (Index i = 0; i < nc_; ++i) {
    if (std::isnan(lower[i]) || std::isnan(upper[i]))
      throw InvalidArgument("lower/upper: NaN bound in row " + std::to_string(i));
  }
  const auto bound = [&](int row, int side) { return side > 0 ? upper[row] : lower[row]; };

  out.status = QPStatus::Solved;
  out.iterations = 0;
  out.fallback = false;
  xu_ = llt_.solve(f);
  xu_ = -xu_;
  gxu_.noalias() = G_ * xu_;
  std::fill(in_ws_.begin(), in_ws_.end(), 0);
  q_ = 0;

  bool infeasible = false;
  for (Index i = 0; i < nc_; ++i)
    if (lower[i] > upper[i]) infeasible = true;

  const std::vector<ActiveRow>* warm = &warm_start;
  if (!infeasible && settings_.method == QPMethod::PrimalDualActiveSet) {
    if (solve_pdas(f, lower, upper, warm_start, out)) return;
    out.fallback = true;
    pd_warm_.clear();
    for (Index i = 0; i < nc_; ++i)
      if (pd_best_[i]) pd_warm_.push_back(ActiveRow{static_cast<int>(i), pd_best_[i]});
    warm = &pd_warm_;
  }

  if (!infeasible) {
    for (const ActiveRow& a : *warm) {
      if (a.row < 0 || a.row >= nc_ || in_ws_[a.row] || (a.side != 1 && a.side != -1)) continue;
      if (!std::isfinite(bound(a.row, a.side))) continue;
      const int q = q_;
      if (ldl_append(a.row)) {
        ws_side_[q] = a.side;
        lam_[q] = 0.0;
      }
    }
  }

  int iter = 0;
  const int max_iter = settings_.max_iter;
  const int pdas_iter = out.iterations;
  while (!infeasible) {
    if (iter >= max_iter) {
      out.status = QPStatus::IterationLimit;
      break;
    }
    // (1) Dual step: stationary point of the dual on W, S_WW λ* = G_W x_u − b_W.
    if (q_ > 0) {
      const int q = q_;
      for (int k = 0; k < q; ++k) lam_star_[k] = gxu_[ws_row_[k]] - bound(ws_row_[k], ws_side_[k]);
      ldl_solve(lam_star_.head(q));
      double alpha = 1.0;
      int block = -1;
      for (int k = 0; k < q; ++k) {
        const double s_star = ws_side_[k] * lam_star_[k];
        if (s_star < -settings_.dual_tol) {
          const double cur = std::max(0.0, ws_side_[k] * lam_[k]);
          const double a = cur / (cur - s_star);
          if (a < alpha) {
            alpha = a;
            block = k;
          }
        }
      }
      if (block >= 0) {
        // Move towards λ* until the first multiplier reaches zero; that row leaves W.
        for (int k = 0; k < q; ++k) lam_[k] += alpha * (lam_star_[k] - lam_[k]);
        ldl_remove(block);
        ++iter;
        continue;
      }
      for (int k = 0; k < q; ++k) lam_[k] = ws_side_[k] * lam_star_[k] < 0 ? 0.0 : lam_star_[k];
    }
    // (2) Primal point x(λ) through G x(λ) = G x_u − S_{:,W} λ_W; pick the most violated row.
    gx_ = gxu_;
    for (int k = 0; k < q_; ++k) gx_.noalias() -= S_.col(ws_row_[k]) * lam_[k];
    int add = -1, add_side = 0;
    double worst = settings_.primal_tol;
    for (Index i = 0; i < nc_; ++i) {
      if (in_ws_[i]) continue;
      const double vu = (gx_[i] - upper[i]) / row_norm_[i];
      const double vl = (lower[i] - gx_[i]) / row_norm_[i];
      if (vu > worst) {
        worst = vu;
        add = static_cast<int>(i);
        add_side = 1;
      } else if (vl > worst) {
        worst = vl;
        add = static_cast<int>(i);
        add_side = -1;
      }
    }
    if (add < 0) break;  // primal and dual feasible, complementary: optimal
    // (3) Add the row. If it depends linearly on W, walk along the dual ray that keeps x fixed
    // (Gᵀd = 0) and raises the dual objective by the violation, until a working multiplier hits
    // zero; with no such multiplier the dual is unbounded and the QP infeasible.
    double lam_c = 0.0;
    for (;;) {
      const int q = q_;
      if (ldl_append(add)) {
        ws_side_[q] = add_side;
        lam_[q] = lam_c;
        break;
      }
      for (int k = 0; k < q; ++k) tmp_[k] = S_(ws_row_[k], add);
      ldl_solve(tmp_.head(q));
      const double pscale = q > 0 ? std::max(1.0, tmp_.head(q).cwiseAbs().maxCoeff()) : 1.0;
      double t = std::numeric_limits<double>::infinity();
      int block = -1;
      for (int k = 0; k < q; ++k) {
        const double dk = -add_side * tmp_[k];  // ray component of λ_k
        const double sd = ws_side_[k] * dk;
        if (sd < -1e-12 * pscale) {
          const double tk = std::max(0.0, ws_side_[k] * lam_[k]) / (-sd);
          if (tk < t) {
            t = tk;
            block = k;
          }
        }
      }
      if (block < 0) {
        infeasible = true;
        break;
      }
      for (int k = 0; k < q; ++k) lam_[k] += t * (-add_side * tmp_[k]);
      lam_c += t * add_side;
      ldl_remove(block);
      ++iter;
      if (iter >= max_iter) break;
    }
    ++iter;
  }
  if (infeasible) out.status = QPStatus::Infeasible;

  out.x = xu_;
  for (int k = 0; k < q_; ++k) out.x.noalias() -= HinvGt_.col(ws_row_[k]) * lam_[k];
  out.lambda.setZero(nc_);
  out.active.resize(q_);
  for (int k = 0; k < q_; ++k) {
    out.lambda[ws_row_[k]] = lam_[k];
    out.active[k] = ActiveRow{ws_row_[k], ws_side_[k]};
  }
  out.iterations = pdas_iter + iter;
  finish(f, lower, upper, out);
}

void DenseQP::finish(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper, QPResult& out) const {
  out.kkt = residuals(out.x, out.lambda, f, lower, upper);
  out.objective = 0.5 * out.x.dot(H_ * out.x) + f.dot(out.x);
}

KKTResiduals DenseQP::residuals(CRef<VecX> x, CRef<VecX> lambda, CRef<VecX> f, CRef<VecX> lower,
                                CRef<VecX> upper) const {
  KKTResiduals r;
  VecX st = H_ * x + f;
  if (nc_ > 0) st.noalias() += G_.transpose() * lambda;
  r.stationarity = st.cwiseAbs().maxCoeff();
  VecX gx = G_ * x;
  for (Index i = 0; i < nc_; ++i) {
    r.primal = std::max({r.primal, gx[i] - upper[i], lower[i] - gx[i]});
    const double l = lambda[i];
    if (l > 0) {
      if (std::isfinite(upper[i]))
        r.complementarity = std::max(r.complementarity, l * std::abs(gx[i] - upper[i]));
      else
        r.dual = std::max(r.dual, l);
    } else if (l < 0) {
      if (std::isfinite(lower[i]))
        r.complementarity = std::max(r.complementarity, -l * std::abs(gx[i] - lower[i]));
      else
        r.dual = std::max(r.dual, -l);
    }
  }
  return r;
}

}  // namespace softkoop::control
