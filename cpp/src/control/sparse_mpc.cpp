// Sparse-form MPC by a primal–dual interior point on CHOLMOD LDLᵀ (see sparse_mpc.hpp).
#include "softkoop/control/sparse_mpc.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::control {

namespace {
using SpIdx = linalg::SparseIndex;

double inf_norm(const VecX& v) { return v.size() ? v.cwiseAbs().maxCoeff() : 0.0; }

// Largest α ∈ (0, 1] with v + α dv ≥ 0 (componentwise).
double max_step(const VecX& v, const VecX& dv) {
  double a = 1.0;
  for (Index i = 0; i < v.size(); ++i)
    if (dv[i] < 0) a = std::min(a, -v[i] / dv[i]);
  return a;
}
}  // namespace

SparseMPC::~SparseMPC() = default;

SparseMPC::SparseMPC(CRef<MatX> A, CRef<MatX> B, CRef<MatX> C, const MPCWeights& w,
                     const MPCConstraints& c, Index horizon, SparseMPCSettings settings)
    : settings_(settings) {
  // The condensed builder validates every argument the same way; running it on a 1-step
  // horizon is cheap and keeps the two forms' input rules identical.
  (void)condense(A, B, C, w, c, 1);
  N_ = A.rows();
  m_ = B.cols();
  p_ = C.rows();
  require(horizon >= 1, "horizon: must be >= 1");
  Nh_ = horizon;
  nx_ = Nh_ * (m_ + N_);
  ne_ = Nh_ * N_;
  A_ = A;
  B_ = B;
  C_ = C;
  Q_ = w.Q;
  QN_ = w.Q_terminal;
  has_rdu_ = w.R_delta.size() > 0;
  Rdu_ = has_rdu_ ? MatX(w.R_delta) : MatX::Zero(m_, m_);
  const Index nc_poly = c.b.size();
  if (nc_poly > 0) {
    E_ = c.E;
    F_ = c.F;
    b_ = c.b;
  }

  // Cost: P (lower triangle kept by the assembly).
  std::vector<Trip> pt;
  const MatX CtQC = 2.0 * C_.transpose() * Q_ * C_;
  const MatX CtQNC = 2.0 * C_.transpose() * QN_ * C_;
  for (Index i = 0; i < Nh_; ++i) {
    const Index ui = u_index(i), zi = z_index(i + 1);
    MatX Ru = 2.0 * w.R;
    if (has_rdu_) Ru += 2.0 * (i + 1 < Nh_ ? 2.0 : 1.0) * Rdu_;
    for (Index a = 0; a < m_; ++a)
      for (Index b = 0; b < m_; ++b)
        if (Ru(a, b) != 0.0) pt.emplace_back(ui + a, ui + b, Ru(a, b));
    if (has_rdu_ && i + 1 < Nh_) {
      const Index un = u_index(i + 1);
      for (Index a = 0; a < m_; ++a)
        for (Index b = 0; b < m_; ++b)
          if (Rdu_(a, b) != 0.0) {
            pt.emplace_back(un + a, ui + b, -2.0 * Rdu_(a, b));
            pt.emplace_back(ui + b, un + a, -2.0 * Rdu_(a, b));
          }
    }
    const MatX& W = (i + 1 == Nh_) ? CtQNC : CtQC;
    for (Index a = 0; a < N_; ++a)
      for (Index b = 0; b < N_; ++b)
        if (W(a, b) != 0.0) pt.emplace_back(zi + a, zi + b, W(a, b));
  }
  P_.resize(nx_, nx_);
  P_.setFromTriplets(pt.begin(), pt.end());

  // Dynamics: z_{i+1} − A z_i − B u_i = (A z0 for i = 0, else 0).
  std::vector<Trip> at;
  for (Index i = 0; i < Nh_; ++i) {
    const Index row = i * N_, ui = u_index(i), zn = z_index(i + 1);
    for (Index a = 0; a < N_; ++a) {
      at.emplace_back(row + a, zn + a, 1.0);
      for (Index k = 0; k < m_; ++k)
        if (B_(a, k) != 0.0) at.emplace_back(row + a, ui + k, -B_(a, k));
      if (i > 0) {
        const Index zi = z_index(i);
        for (Index b = 0; b < N_; ++b)
          if (A_(a, b) != 0.0) at.emplace_back(row + a, zi + b, -A_(a, b));
      }
    }
  }
  Aeq_.resize(ne_, nx_);
  Aeq_.setFromTriplets(at.begin(), at.end());

  // One-sided inequality rows.
  std::vector<Trip> gt;
  Index r = 0;
  const bool has_box = c.u_min.size() > 0 || c.u_max.size() > 0;
  for (Index i = 0; i < Nh_; ++i) {
    const Index ui = u_index(i);
    if (has_box)
      for (Index k = 0; k < m_; ++k) {
        if (c.u_max.size() && std::isfinite(c.u_max[k])) {
          gt.emplace_back(r++, ui + k, 1.0);
          rows_.push_back({0, int(k), 1.0, c.u_max[k]});
        }
        if (c.u_min.size() && std::isfinite(c.u_min[k])) {
          gt.emplace_back(r++, ui + k, -1.0);
          rows_.push_back({0, int(k), -1.0, -c.u_min[k]});
        }
      }
    if (c.du_max.size())
      for (Index k = 0; k < m_; ++k) {
        if (!std::isfinite(c.du_max[k])) continue;
        for (double sgn : {1.0, -1.0}) {
          gt.emplace_back(r, ui + k, sgn);
          if (i > 0) gt.emplace_back(r, u_index(i - 1) + k, -sgn);
          rows_.push_back({i == 0 ? 1 : 0, int(k), sgn, c.du_max[k]});
          ++r;
        }
      }
    for (Index j = 0; j < nc_poly; ++j) {
      for (Index k = 0; k < m_; ++k)
        if (F_(j, k) != 0.0) gt.emplace_back(r, ui + k, F_(j, k));
      if (i > 0) {
        const Index zi = z_index(i);
        for (Index a = 0; a < N_; ++a)
          if (E_(j, a) != 0.0) gt.emplace_back(r, zi + a, E_(j, a));
      }
      rows_.push_back({i == 0 ? 2 : 0, int(j), 1.0, b_[j]});
      ++r;
    }
  }
  G_.resize(r, nx_);
  G_.setFromTriplets(gt.begin(), gt.end());
}

SparseMPC::Sp SparseMPC::assemble(const VecX& w) const {
  std::vector<Trip> t = base_trip_;
  t.reserve(base_trip_.size() + gwg_.size());
  for (const Pair& q : gwg_) t.emplace_back(q.r, q.c, w[q.row] * q.g);
  Sp K(nx_ + ne_, nx_ + ne_);
  K.setFromTriplets(t.begin(), t.end());
  return K;
}

bool SparseMPC::polish(const Sp& G, const VecX& q, const VecX& beq, const VecX& h, const VecX& s,
                       const VecX& zd, VecX& x) {
  std::vector<Index> act;
  for (Index j = 0; j < s.size(); ++j)
    if (s[j] < zd[j]) act.push_back(j);
  const Index na = static_cast<Index>(act.size());
  const Index n = nx_ + ne_ + na;
  const double reg = settings_.reg;
  // Rows of G on the active set, as equalities.
  Sp Ga(na, nx_);
  {
    std::vector<Trip> t;
    Eigen::SparseMatrix<double, Eigen::RowMajor, SpIdx> Gr = G;
    for (Index a = 0; a < na; ++a)
      for (Eigen::SparseMatrix<double, Eigen::RowMajor, SpIdx>::InnerIterator it(Gr, act[a]); it;
           ++it)
        t.emplace_back(a, it.col(), it.value());
    Ga.setFromTriplets(t.begin(), t.end());
  }
  std::vector<Trip> t0, tr;
  for (Index k = 0; k < P_.outerSize(); ++k)
    for (Sp::InnerIterator it(P_, k); it; ++it)
      if (it.row() >= it.col()) t0.emplace_back(it.row(), it.col(), it.value());
  for (Index k = 0; k < Aeq_.outerSize(); ++k)
    for (Sp::InnerIterator it(Aeq_, k); it; ++it)
      t0.emplace_back(nx_ + it.row(), it.col(), it.value());
  for (Index k = 0; k < Ga.outerSize(); ++k)
    for (Sp::InnerIterator it(Ga, k); it; ++it)
      t0.emplace_back(nx_ + ne_ + it.row(), it.col(), it.value());
  tr = t0;
  for (Index i = 0; i < nx_; ++i) tr.emplace_back(i, i, reg);
  for (Index i = nx_; i < n; ++i) tr.emplace_back(i, i, -reg);
  Sp K0(n, n), Kr(n, n);
  K0.setFromTriplets(t0.begin(), t0.end());
  Kr.setFromTriplets(tr.begin(), tr.end());
  const Sp K0full = Sp(K0.selfadjointView<Eigen::Lower>());
  VecX rhs(n);
  rhs << -q, beq, VecX::NullaryExpr(na, [&](Index a) { return h[act[a]]; });
  VecX sol;
  try {
    linalg::CholeskyFactor f(Kr, linalg::CholeskyFactor::Kind::LDLT);
    sol = f.solve(rhs);
    for (int it = 0; it < 10; ++it) {
      VecX res = rhs - K0full * sol;
      if (inf_norm(res) <= 1e-14 * (1.0 + inf_norm(rhs))) break;
      sol += f.solve(res);
    }
  } catch (const std::exception&) {
    return false;
  }
  if (!sol.allFinite()) return false;
  const VecX xp = sol.head(nx_);
  const VecX lam = sol.tail(na);
  // Accept only a primal and dual feasible point whose KKT residual is small.
  const double ptol = 1e-9 * (1.0 + inf_norm(h));
  if (((G * xp - h).array() > ptol).any()) return false;
  if (inf_norm(Aeq_ * xp - beq) > ptol) return false;
  if ((lam.array() < -1e-9 * (1.0 + inf_norm(lam))).any()) {
    // Degenerate active sets (e.g. a box row equal to a sum of Δu rows) make the multipliers
    // non-unique and the regularised solve may return a mixed-sign set although x is the
    // face minimiser. A feasible face minimiser that is no worse than the interior-point
    // point is then the optimum (strict convexity); otherwise the face was wrong.
    const auto obj = [&](const VecX& v) { return 0.5 * v.dot(P_ * v) + q.dot(v); };
    const double fx = obj(x), fp = obj(xp);
    if (fp > fx + 1e-12 * (1.0 + std::abs(fx))) return false;
  }
  x = xp;
  return true;
}

SparseMPCResult SparseMPC::solve(CRef<VecX> z0, CRef<VecX> reference, CRef<VecX> u_prev,
                                 bool has_u_prev) {
  require_shape(z0, N_, 1, "z0");
  require_shape(reference, p_ * Nh_, 1, "reference");
  require_shape(u_prev, m_, 1, "u_prev");
  require_finite(z0, "z0");
  require_finite(reference, "reference");
  require_finite(u_prev, "u_prev");
  SparseMPCResult out;

  // Linear cost and right-hand sides for this step.
  VecX q = VecX::Zero(nx_);
  for (Index i = 0; i < Nh_; ++i) {
    const MatX& Qi = (i + 1 == Nh_) ? QN_ : Q_;
    q.segment(z_index(i + 1), N_) = -2.0 * C_.transpose() * (Qi * reference.segment(i * p_, p_));
  }
  if (has_rdu_) q.segment(u_index(0), m_) = -2.0 * Rdu_ * u_prev;
  VecX beq = VecX::Zero(ne_);
  beq.head(N_) = A_ * z0;
  // Select the rows used this step (stage-0 Δu rows need u_prev).
  std::vector<Index> use;
  VecX hall(rows_.size());
  for (Index j = 0; j < static_cast<Index>(rows_.size()); ++j) {
    const RowInfo& ri = rows_[j];
    if (ri.kind == 1 && !has_u_prev) continue;
    double hv = ri.value;
    if (ri.kind == 1) hv += ri.sign * u_prev[ri.k];
    if (ri.kind == 2) hv -= E_.row(ri.k).dot(z0);
    hall[j] = hv;
    use.push_back(j);
  }
  const Index ni = static_cast<Index>(use.size());
  Sp G(ni, nx_);
  VecX h(ni);
  {
    Eigen::SparseMatrix<double, Eigen::RowMajor, SpIdx> Gr = G_;
    std::vector<Trip> t;
    for (Index a = 0; a < ni; ++a) {
      h[a] = hall[use[a]];
      for (Eigen::SparseMatrix<double, Eigen::RowMajor, SpIdx>::InnerIterator it(Gr, use[a]); it;
           ++it)
        t.emplace_back(a, it.col(), it.value());
    }
    G.setFromTriplets(t.begin(), t.end());
  }

  // KKT structure for this row set: P + ρI, Aeq, −δI, and the pattern of Gᵀ W G.
  double reg = settings_.reg;
  const auto build_base = [&](double r) {
    base_trip_.clear();
    for (Index k = 0; k < P_.outerSize(); ++k)
      for (Sp::InnerIterator it(P_, k); it; ++it)
        if (it.row() >= it.col()) base_trip_.emplace_back(it.row(), it.col(), it.value());
    for (Index i = 0; i < nx_; ++i) base_trip_.emplace_back(i, i, r);
    for (Index k = 0; k < Aeq_.outerSize(); ++k)
      for (Sp::InnerIterator it(Aeq_, k); it; ++it)
        base_trip_.emplace_back(nx_ + it.row(), it.col(), it.value());
    for (Index i = 0; i < ne_; ++i) base_trip_.emplace_back(nx_ + i, nx_ + i, -r);
  };
  build_base(reg);
  // LDLᵀ without pivoting is stable for quasi-definite matrices only up to the conditioning
  // that δ, ρ buy; late interior-point iterations (W spanning many decades) can hit a zero
  // pivot. Then raise the regularisation (the Newton step becomes slightly inexact, which the
  // interior point tolerates; polishing restores the exact answer).
  const auto factorize = [&](const VecX& wv, bool fresh) {
    for (;;) {
      try {
        if (fresh || !kkt_)
          kkt_ = std::make_unique<linalg::CholeskyFactor>(assemble(wv),
                                                          linalg::CholeskyFactor::Kind::LDLT);
        else
          kkt_->refactorize(assemble(wv));
        return;
      } catch (const NotPositiveDefinite&) {
        if (reg >= 1e-4) throw;
        reg *= 100.0;
        build_base(reg);
        fresh = true;
      }
    }
  };
  gwg_.clear();
  {
    Eigen::SparseMatrix<double, Eigen::RowMajor, SpIdx> Gr = G;
    for (Index j = 0; j < ni; ++j) {
      std::vector<std::pair<SpIdx, double>> e;
      for (Eigen::SparseMatrix<double, Eigen::RowMajor, SpIdx>::InnerIterator it(Gr, j); it; ++it)
        e.emplace_back(it.col(), it.value());
      for (const auto& a : e)
        for (const auto& b : e)
          if (a.first >= b.first) gwg_.push_back({a.first, b.first, a.second * b.second, j});
    }
  }

  const auto finish = [&](SparseMPCResult& res, const VecX& x) {
    res.U.resize(m_ * Nh_);
    for (Index i = 0; i < Nh_; ++i) res.U.segment(i * m_, m_) = x.segment(u_index(i), m_);
  };

  VecX x = VecX::Zero(nx_), y = VecX::Zero(ne_), s = VecX::Ones(ni), zd = VecX::Ones(ni);
  factorize(VecX::Ones(ni), true);
  {
    VecX rhs(nx_ + ne_);
    rhs << -q, beq;
    VecX sol = kkt_->solve(rhs);
    x = sol.head(nx_);
    y = sol.tail(ne_);
    if (ni > 0) {
      s = h - G * x;
      const double smin = s.minCoeff();
      if (smin < 1.0) s.array() += 1.0 - std::min(smin, 0.0);
    }
  }
  const double scale_q = 1.0 + inf_norm(q), scale_b = 1.0 + std::max(inf_norm(beq), inf_norm(h));
  const double tol = settings_.tol;
  bool converged = false;
  int iter = 0;
  VecX rd, rp, ri, w, dx, dy, ds, dz, rhs(nx_ + ne_), sol;
  const auto direction = [&](const VecX& rc) {
    // Δz = (z∘r_i − r_c)/s + W G Δx, Δs = −r_i − G Δx (see header derivation).
    VecX t = (zd.cwiseProduct(ri) - rc).cwiseQuotient(s);
    rhs.head(nx_) = -rd - G.transpose() * t;
    rhs.tail(ne_) = -rp;
    sol = kkt_->solve(rhs);
    dx = sol.head(nx_);
    dy = sol.tail(ne_);
    VecX Gdx = G * dx;
    dz = t + w.cwiseProduct(Gdx);
    ds = -ri - Gdx;
  };
  for (; iter < settings_.max_iter; ++iter) {
    rd = P_ * x + q + Aeq_.transpose() * y;
    if (ni > 0) rd += G.transpose() * zd;
    rp = Aeq_ * x - beq;
    ri = ni > 0 ? VecX(G * x + s - h) : VecX();
    const double mu = ni > 0 ? s.dot(zd) / double(ni) : 0.0;
    out.dual_residual = inf_norm(rd);
    out.primal_residual = std::max(inf_norm(rp), inf_norm(ri));
    out.gap = mu;
    if (out.dual_residual <= tol * scale_q && out.primal_residual <= tol * scale_b &&
        mu <= tol * scale_b) {
      converged = true;
      break;
    }
    w = ni > 0 ? VecX(zd.cwiseQuotient(s)) : VecX();
    if (ni > 0) factorize(w, false);
    if (ni == 0) {
      direction(VecX());
      x += dx;
      y += dy;
      continue;
    }
    // Predictor (affine scaling), then Mehrotra corrector with σ = (μ_aff / μ)³.
    direction(s.cwiseProduct(zd));
    const double a_aff = std::min(max_step(s, ds), max_step(zd, dz));
    const double mu_aff = (s + a_aff * ds).dot(zd + a_aff * dz) / double(ni);
    const double sigma = std::pow(mu_aff / mu, 3);
    const VecX rc = s.cwiseProduct(zd) + ds.cwiseProduct(dz) - VecX::Constant(ni, sigma * mu);
    direction(rc);
    const double a = std::min(1.0, 0.99 * std::min(max_step(s, ds), max_step(zd, dz)));
    x += a * dx;
    y += a * dy;
    s += a * ds;
    zd += a * dz;
    s = s.cwiseMax(1e-300);
    zd = zd.cwiseMax(1e-300);
  }
  out.iterations = iter;
  if (!converged) {
    // No convergence: a persistent primal residual with growing duals means an empty feasible
    // set (the interior point's certificate is only approximate; see the dense solver for an
    // exact one).
    out.status = out.primal_residual > std::sqrt(tol) * scale_b ? QPStatus::Infeasible
                                                                : QPStatus::IterationLimit;
    finish(out, x);
    return out;
  }
  if (settings_.polish && ni > 0) {
    VecX xp = x;
    if (polish(G, q, beq, h, s, zd, xp)) {
      x = xp;
      out.polished = true;
      out.gap = 0;
    }
  }
  finish(out, x);
  return out;
}

}  // namespace softkoop::control
