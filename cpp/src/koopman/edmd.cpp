#include "softkoop/koopman/edmd.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/linalg/sparse.hpp"

namespace softkoop::koopman {

std::vector<Index> learned_rows(const Dictionary& dict, bool structured) {
  const Index N = dict.n_features();
  std::vector<Index> rows;
  if (!structured) {
    for (Index i = 0; i < N; ++i) rows.push_back(i);
    return rows;
  }
  for (Index i = 0; i < dict.n_outputs(); ++i) rows.push_back(i);        // y_{k+1}
  for (Index i = dict.extra_begin(); i < N - 1; ++i) rows.push_back(i);  // monomials, RBFs
  return rows;
}

void structural_rows(const Dictionary& dict, MatX& A, MatX& B) {
  const Index p = dict.n_outputs(), m = dict.n_inputs(), d = dict.delays(), N = dict.n_features();
  A.setZero(N, N);
  B.setZero(N, m);
  // zeta_{k+1} block i (y_{k+1-i}, i >= 1) is zeta_k block i - 1.
  for (Index i = 1; i <= d; ++i)
    for (Index r = 0; r < p; ++r) A(i * p + r, (i - 1) * p + r) = 1.0;
  const Index uo = p * (d + 1);
  if (d >= 1) {
    for (Index r = 0; r < m; ++r) B(uo + r, r) = 1.0;  // newest delayed input is u_k itself
    for (Index i = 1; i < d; ++i)
      for (Index r = 0; r < m; ++r) A(uo + i * m + r, uo + (i - 1) * m + r) = 1.0;
  }
  A(N - 1, N - 1) = 1.0;  // the constant stays 1
}

Index check_trajectories(const Dictionary& dict, const std::vector<Trajectory>& trajs) {
  require(!trajs.empty(), "Y: at least one trajectory is needed");
  const Index p = dict.n_outputs(), m = dict.n_inputs(), d = dict.delays();
  Index total = 0;
  for (size_t i = 0; i < trajs.size(); ++i) {
    const auto& t = trajs[i];
    std::ostringstream os;
    if (t.Y.cols() != p || t.U.cols() != m || t.U.rows() != t.Y.rows()) {
      os << "trajectory " << i << ": expected Y (T, " << p << ") and U (T, " << m
         << ") with the same T, got Y (" << t.Y.rows() << ", " << t.Y.cols() << ") and U ("
         << t.U.rows() << ", " << t.U.cols() << ")";
      throw InvalidArgument(os.str());
    }
    if (t.Y.rows() < d + 2) {
      os << "trajectory " << i << ": has " << t.Y.rows() << " samples, needs at least d + 2 = "
         << d + 2 << " to form one snapshot pair";
      throw InvalidArgument(os.str());
    }
    for (Index k = 0; k < t.Y.rows(); ++k) {
      if (!t.Y.row(k).allFinite() || (m > 0 && !t.U.row(k).allFinite())) {
        os << "trajectory " << i << ": sample " << k << " contains NaN or inf; remove or impute it";
        throw InvalidArgument(os.str());
      }
    }
    total += pairs_in(t.Y.rows(), d);
  }
  return total;
}

void accumulate_gram(const Dictionary& dict, const std::vector<Trajectory>& trajs,
                     const std::vector<Index>& rows, Index chunk, MatX& G, MatX& H) {
  const Index n = dict.n_features() + dict.n_inputs();
  G.setZero(n, n);
  H.setZero(static_cast<Index>(rows.size()), n);
  for (const auto& t : trajs)
    for_each_pair_chunk(dict, t, rows, chunk, [&](const MatX& V, const MatX& W) {
      G.selfadjointView<Eigen::Lower>().rankUpdate(V);
      H.noalias() += W * V.transpose();
    });
  G.triangularView<Eigen::StrictlyUpper>() = G.transpose();
}

namespace {

// Solve X (r x n) = H (G + alpha I)^{-1} by LL^T; returns false if singular/ill-conditioned.
bool solve_normal(MatX G, const MatX& H, double alpha, double rcond_min, Eigen::LLT<MatX>& llt,
                  MatX& X, double& rcond) {
  G.diagonal().array() += alpha;
  llt.compute(G);
  if (llt.info() != Eigen::Success) {
    rcond = 0.0;
    return false;
  }
  rcond = llt.rcond();
  if (!(rcond >= rcond_min)) return false;
  X = llt.solve(H.transpose()).transpose();
  return true;
}

// Iterative refinement with the residual recomputed from the data (not from G):
//   X += [sum (w - X v) v^T - alpha X] (G + alpha I)^{-1}.
// Forming G loses cond(G) * eps = cond(V)^2 * eps relative accuracy; each step multiplies the
// error by about that factor, so one or two steps recover least-squares accuracy whenever
// cond(V)^2 eps << 1 at the price of one extra pass over the data per step.
void refine_normal(const Dictionary& dict, const std::vector<Trajectory>& trajs,
                   const std::vector<Index>& rows, const EdmdOptions& opt,
                   const Eigen::LLT<MatX>& llt, MatX& X) {
  MatX E(X.rows(), X.cols()), R;
  for (int it = 0; it < opt.refine_steps; ++it) {
    E.noalias() = -opt.alpha * X;
    for (const auto& t : trajs)
      for_each_pair_chunk(dict, t, rows, opt.chunk, [&](const MatX& V, const MatX& W) {
        R = W;
        R.noalias() -= X * V;
        E.noalias() += R * V.transpose();
      });
    X += llt.solve(E.transpose()).transpose();
  }
}

// QR path: compress [V^T | W^T] chunk by chunk into R (n x n) and Q^T W^T, then SPQR.
void solve_qr(const Dictionary& dict, const std::vector<Trajectory>& trajs,
              const std::vector<Index>& rows, const EdmdOptions& opt, MatX& X, Index& rank) {
  const Index n = dict.n_features() + dict.n_inputs();
  const Index r = static_cast<Index>(rows.size());
  MatX R = MatX::Zero(n, n);
  MatX QtW = MatX::Zero(n, r);
  // Tikhonov as sqrt(alpha) I extra rows with zero targets: same minimiser as G + alpha I.
  R.diagonal().setConstant(std::sqrt(opt.alpha));
  MatX stack, rhs;
  const Index chunk = std::max(opt.chunk, n);
  for (const auto& t : trajs)
    for_each_pair_chunk(dict, t, rows, chunk, [&](const MatX& V, const MatX& W) {
      const Index K = V.cols();
      stack.resize(n + K, n);
      stack.topRows(n) = R;
      stack.bottomRows(K) = V.transpose();
      rhs.resize(n + K, r);
      rhs.topRows(n) = QtW;
      rhs.bottomRows(K) = W.transpose();
      Eigen::HouseholderQR<Eigen::Ref<MatX>> qr(stack);  // in place
      rhs.applyOnTheLeft(qr.householderQ().transpose());
      R = stack.topRows(n).triangularView<Eigen::Upper>();
      QtW = rhs.topRows(n);
    });
  auto res = linalg::sparse_qr_lstsq(R, QtW);
  X = res.x.transpose();
  rank = res.rank;
}

}  // namespace

EdmdResult fit_edmd(const Dictionary& dict, const std::vector<Trajectory>& trajs,
                    const EdmdOptions& opt) {
  require(std::isfinite(opt.alpha) && opt.alpha >= 0.0, "alpha: must be finite and >= 0");
  EdmdResult out;
  const Index N = dict.n_features(), m = dict.n_inputs(), p = dict.n_outputs();
  const Index n = N + m;
  out.n_regressors = n;
  out.n_pairs = check_trajectories(dict, trajs);
  if (opt.alpha == 0.0 && out.n_pairs < n) {
    std::ostringstream os;
    os << "Y: " << out.n_pairs << " snapshot pairs for " << n
       << " unknowns per row (N = " << N << " dictionary terms + m = " << m
       << " inputs); at least " << n << " pairs are needed (add data, lower degree/delays, "
       << "or set alpha > 0)";
    throw InvalidArgument(os.str());
  }
  out.learned_rows = learned_rows(dict, opt.structured);
  structural_rows(dict, out.A, out.B);
  if (!opt.structured) {
    out.A.setZero();
    out.B.setZero();
  }
  MatX X;
  bool use_qr = opt.solver == Solver::QR;
  MatX G, H;
  if (!use_qr || opt.output_map == OutputMap::LeastSquares)
    accumulate_gram(dict, trajs, out.learned_rows, opt.chunk, G, H);
  if (!use_qr) {
    Eigen::LLT<MatX> llt;
    if (solve_normal(G, H, opt.alpha, opt.rcond_min, llt, X, out.rcond)) {
      out.solver_used = "cholesky";
      out.rank = n;
      if (out.rcond < opt.refine_below) {
        refine_normal(dict, trajs, out.learned_rows, opt, llt, X);
        out.refined = true;
      }
    } else {
      std::ostringstream os;
      os << "the regression is rank deficient or ill-conditioned (Cholesky rcond = " << out.rcond
         << " < " << opt.rcond_min << ", e.g. constant channels or too little excitation); ";
      if (!opt.fallback_to_qr)
        throw SolverError(os.str() + "use solver='qr' or alpha > 0");
      os << "took the rank-revealing QR path (pass solver='qr' to skip the Cholesky attempt)";
      out.warnings.push_back(os.str());
      use_qr = true;
    }
  }
  if (use_qr) {
    solve_qr(dict, trajs, out.learned_rows, opt, X, out.rank);
    out.solver_used = "qr";
    if (out.rank < n) {
      std::ostringstream os;
      os << "rank deficient regression: numerical rank " << out.rank << " of " << n
         << " regressors; returned the basic solution (dependent columns get zero weight)";
      out.warnings.push_back(os.str());
    }
  }
  require(X.allFinite(), "fit produced non-finite coefficients; check the data scaling");
  for (size_t i = 0; i < out.learned_rows.size(); ++i) {
    const Index row = out.learned_rows[i];
    out.A.row(row) = X.row(static_cast<Index>(i)).head(N);
    out.B.row(row) = X.row(static_cast<Index>(i)).tail(m);
  }
  out.C = MatX::Zero(p, N);
  if (opt.output_map == OutputMap::Select) {
    out.C.leftCols(p).setIdentity();
  } else {
    // eq. 2.11: min sum ||y_k - C psi_k||^2; y_k are psi rows 0..p-1, so the Gram blocks
    // are sub-blocks of G. Complete orthogonal decomposition copes with singular Psi Psi^T.
    MatX Gpsi = G.topLeftCorner(N, N);
    MatX Hy = G.topLeftCorner(p, N);
    Eigen::CompleteOrthogonalDecomposition<MatX> cod(Gpsi);
    out.C = cod.solve(Hy.transpose()).transpose();
  }
  return out;
}

}  // namespace softkoop::koopman
