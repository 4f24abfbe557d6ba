// Condensed MPC build (see condensed.hpp for the formulation).
#include "softkoop/control/condensed.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::control {

namespace {

void check_weight(const MatX& W, Index n, const char* name, bool definite) {
  require_shape(W, n, n, name);
  require_finite(W, name);
  require_symmetric(W, name);
  Eigen::SelfAdjointEigenSolver<MatX> es(W, Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues().minCoeff();
  const double scale = std::max(1.0, es.eigenvalues().cwiseAbs().maxCoeff());
  if (definite ? !(lo > 1e-12 * scale) : (lo < -1e-10 * scale)) {
    std::ostringstream os;
    os << name << ": matrix must be positive " << (definite ? "definite" : "semidefinite")
       << " (smallest eigenvalue " << lo << ")";
    throw InvalidArgument(os.str());
  }
}

}  // namespace

CondensedMPC condense(CRef<MatX> A, CRef<MatX> B, CRef<MatX> C, const MPCWeights& w,
                      const MPCConstraints& c, Index horizon) {
  require_square(A, "A");
  const Index N = A.rows(), m = B.cols(), p = C.rows();
  require(N > 0 && m > 0 && p > 0, "A, B, C: empty model");
  require_shape(B, N, m, "B");
  require_shape(C, p, N, "C");
  require_finite(A, "A");
  require_finite(B, "B");
  require_finite(C, "C");
  require(horizon >= 1, "horizon: must be >= 1");
  check_weight(w.Q, p, "Q", false);
  check_weight(w.Q_terminal, p, "Q_terminal", false);
  check_weight(w.R, m, "R", true);
  const bool has_rdu = w.R_delta.size() > 0;
  if (has_rdu) check_weight(w.R_delta, m, "R_delta", false);

  CondensedMPC out;
  out.N = N;
  out.m = m;
  out.p = p;
  out.horizon = horizon;
  const Index Nh = horizon, n = m * Nh, P = p * Nh;

  // Markov blocks by recursion: Pk = C A^k, markov[k] = C A^k B, Φ block k = C A^{k+1}.
  std::vector<MatX> markov(Nh);
  MatX Phi(P, N);
  MatX Pk = C;
  for (Index k = 0; k < Nh; ++k) {
    markov[k].noalias() = Pk * B;
    MatX next = Pk * A;
    Pk.swap(next);
    Phi.middleRows(k * p, p) = Pk;
  }
  // Γ (block row i ↔ y_{i+1}, block column j ↔ u_j): C A^{i−j} B for j ≤ i.
  MatX Gam = MatX::Zero(P, n);
  for (Index i = 0; i < Nh; ++i)
    for (Index j = 0; j <= i; ++j) Gam.block(i * p, j * m, p, m) = markov[i - j];
  MatX QG(P, n);
  for (Index i = 0; i < Nh; ++i) {
    const MatX& Qi = (i == Nh - 1) ? w.Q_terminal : w.Q;
    QG.middleRows(i * p, p).leftCols((i + 1) * m).noalias() =
        Qi * Gam.middleRows(i * p, p).leftCols((i + 1) * m);
    QG.middleRows(i * p, p).rightCols(n - (i + 1) * m).setZero();
  }
  out.H.setZero(n, n);
  out.H.triangularView<Eigen::Lower>() = Gam.transpose() * QG;
  for (Index i = 0; i < Nh; ++i) {
    out.H.block(i * m, i * m, m, m) += w.R;
    if (has_rdu) {
      // Dᵀ R_Δ D: D has identity blocks on the diagonal and −I below it.
      out.H.block(i * m, i * m, m, m) += (i + 1 < Nh ? 2.0 : 1.0) * w.R_delta;
      if (i + 1 < Nh) out.H.block((i + 1) * m, i * m, m, m) -= w.R_delta;
    }
  }
  out.H *= 2.0;
  out.H.triangularView<Eigen::StrictlyUpper>() = out.H.transpose();
  out.M1.noalias() = 2.0 * QG.transpose() * Phi;
  out.M2 = -2.0 * QG.transpose();
  out.M3.setZero(n, m);
  if (has_rdu) out.M3.topRows(m) = -2.0 * w.R_delta;

  // Constraint rows.
  const double inf = std::numeric_limits<double>::infinity();
  const bool has_box = c.u_min.size() > 0 || c.u_max.size() > 0;
  const bool has_du = c.du_max.size() > 0;
  const Index nc_poly = c.E.rows() > 0 || c.F.rows() > 0 || c.b.size() > 0 ? c.b.size() : 0;
  VecX umin = c.u_min.size() ? VecX(c.u_min) : VecX::Constant(m, -inf);
  VecX umax = c.u_max.size() ? VecX(c.u_max) : VecX::Constant(m, inf);
  if (has_box) {
    require_shape(umin, m, 1, "u_min");
    require_shape(umax, m, 1, "u_max");
    for (Index k = 0; k < m; ++k) {
      require(!std::isnan(umin[k]) && !std::isnan(umax[k]), "u_min/u_max: NaN bound");
      if (umin[k] > umax[k]) {
        std::ostringstream os;
        os << "u_min/u_max: u_min[" << k << "] = " << umin[k] << " > u_max[" << k
           << "] = " << umax[k];
        throw InvalidArgument(os.str());
      }
    }
  }
  if (has_du) {
    require_shape(c.du_max, m, 1, "du_max");
    for (Index k = 0; k < m; ++k)
      require(!std::isnan(c.du_max[k]) && c.du_max[k] >= 0, "du_max: entries must be >= 0");
  }
  if (nc_poly > 0) {
    require_shape(c.E, nc_poly, N, "E");
    require_shape(c.F, nc_poly, m, "F");
    require_finite(c.E, "E");
    require_finite(c.F, "F");
    require_finite(c.b, "b");
  }
  out.n_poly = nc_poly;
  Index off = 0;
  if (has_box) {
    out.box_offset = off;
    off += m;
  }
  if (has_du) {
    out.du_offset = off;
    off += m;
  }
  if (nc_poly > 0) {
    out.poly_offset = off;
    off += nc_poly;
  }
  out.rows_per_stage = off;
  const Index nc = off * Nh;

  // E A^k and E A^k B for the polyhedral rows.
  std::vector<MatX> EAkB;
  if (nc_poly > 0) {
    out.Psi.resize(nc_poly * Nh, N);
    MatX EAk = c.E;
    EAkB.resize(Nh);
    for (Index k = 0; k < Nh; ++k) {
      out.Psi.middleRows(k * nc_poly, nc_poly) = EAk;
      EAkB[k].noalias() = EAk * B;
      MatX next = EAk * A;
      EAk.swap(next);
    }
  }
  std::vector<Eigen::Triplet<double, int>> trip;
  out.lower0.setConstant(nc, -inf);
  out.upper0.setConstant(nc, inf);
  for (Index i = 0; i < Nh; ++i) {
    const Index base = i * off;
    if (has_box)
      for (Index k = 0; k < m; ++k) {
        trip.emplace_back(int(base + out.box_offset + k), int(i * m + k), 1.0);
        out.lower0[base + out.box_offset + k] = umin[k];
        out.upper0[base + out.box_offset + k] = umax[k];
      }
    if (has_du)
      for (Index k = 0; k < m; ++k) {
        const int row = int(base + out.du_offset + k);
        trip.emplace_back(row, int(i * m + k), 1.0);
        if (i > 0) trip.emplace_back(row, int((i - 1) * m + k), -1.0);
        out.lower0[row] = -c.du_max[k];
        out.upper0[row] = c.du_max[k];
      }
    if (nc_poly > 0)
      for (Index r = 0; r < nc_poly; ++r) {
        const int row = int(base + out.poly_offset + r);
        for (Index j = 0; j < i; ++j)
          for (Index k = 0; k < m; ++k) {
            const double v = EAkB[i - 1 - j](r, k);
            if (v != 0.0) trip.emplace_back(row, int(j * m + k), v);
          }
        for (Index k = 0; k < m; ++k)
          if (c.F(r, k) != 0.0) trip.emplace_back(row, int(i * m + k), c.F(r, k));
        out.upper0[row] = c.b[r];
      }
  }
  out.G.resize(nc, n);
  out.G.setFromTriplets(trip.begin(), trip.end());
  out.G.makeCompressed();
  return out;
}

void CondensedMPC::linear_term(CRef<VecX> z0, CRef<VecX> r, CRef<VecX> u_prev,
                               Eigen::Ref<VecX> f) const {
  require_shape(z0, N, 1, "z0");
  require_shape(r, p * horizon, 1, "reference");
  require_shape(u_prev, m, 1, "u_prev");
  f.noalias() = M1 * z0;
  f.noalias() += M2 * r;
  f.noalias() += M3 * u_prev;
}

void CondensedMPC::bounds(CRef<VecX> z0, CRef<VecX> u_prev, bool has_u_prev, Eigen::Ref<VecX> lower,
                          Eigen::Ref<VecX> upper) const {
  lower = lower0;
  upper = upper0;
  if (du_offset >= 0) {
    const double inf = std::numeric_limits<double>::infinity();
    for (Index k = 0; k < m; ++k) {
      const Index row = du_offset + k;
      if (has_u_prev) {
        lower[row] = lower0[row] + u_prev[k];
        upper[row] = upper0[row] + u_prev[k];
      } else {
        lower[row] = -inf;
        upper[row] = inf;
      }
    }
  }
  if (n_poly > 0) {
    for (Index i = 0; i < horizon; ++i) {
      const Index row = i * rows_per_stage + poly_offset;
      upper.segment(row, n_poly).noalias() -= Psi.middleRows(i * n_poly, n_poly) * z0;
    }
  }
}

std::vector<ActiveRow> CondensedMPC::shift(const std::vector<ActiveRow>& active) const {
  std::vector<ActiveRow> out;
  out.reserve(active.size());
  for (const ActiveRow& a : active)
    if (a.row >= rows_per_stage) out.push_back(ActiveRow{int(a.row - rows_per_stage), a.side});
  return out;
}

}  // namespace softkoop::control
