#include "softkoop/koopman/edmd.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <cmath>
#include <sstream>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/parallel.hpp"
#include "softkoop/linalg/sparse.hpp"
#include "gram_kernels.hpp"
#include "softkoop/common/isa.hpp"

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
      os << "trajectory " << i << ": has " << t.Y.rows()
         << " samples, needs at least d + 2 = " << d + 2 << " to form one snapshot pair";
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

Index copy_source(const Dictionary& dict, Index row) {
  const Index p = dict.n_outputs(), m = dict.n_inputs(), d = dict.delays(), N = dict.n_features();
  const Index uo = p * (d + 1);
  if (row == N - 1) return N - 1;                         // constant
  if (row >= p && row < uo) return row - p;               // y_{k+1-i} = zeta_k block i - 1
  if (row >= uo && row < uo + m) return N + (row - uo);   // newest delayed input = u_k
  if (row >= uo + m && row < uo + m * d) return row - m;  // u_{k-i} = zeta_k u-block i - 1
  return -1;
}

void pair_chunk(const Dictionary& dict, const Trajectory& traj, const std::vector<Index>& rows,
                Index start, Index K, MatX& Zeta, MatX& Psi, MatX& V, MatX& W) {
  const Index d = dict.delays(), N = dict.n_features(), m = dict.n_inputs();
  const Index k0 = d + start;  // first zeta_k of the chunk
  Zeta.resize(dict.n_zeta(), K + 1);
  Psi.resize(N, K + 1);
  dict.delay_states(traj.Y, traj.U, k0, K + 1, Zeta);
  dict.lift_columns(Zeta, Psi);
  V.resize(N + m, K);
  V.topRows(N) = Psi.leftCols(K);
  if (m > 0) V.bottomRows(m) = traj.U.middleRows(k0, K).transpose();
  W.resize(static_cast<Index>(rows.size()), K);
  for (size_t r = 0; r < rows.size(); ++r) W.row(static_cast<Index>(r)) = Psi.row(rows[r]).tail(K);
}

void accumulate_gram(const Dictionary& dict, const std::vector<Trajectory>& trajs,
                     const std::vector<Index>& rows, Index chunk, MatX& G, MatX& H, int threads) {
  const Index n = dict.n_features() + dict.n_inputs();
  chunk = std::max<Index>(chunk, 1);
  std::vector<Index> fresh, fresh_pos;  // rows that must be accumulated, and where they go
  for (size_t i = 0; i < rows.size(); ++i)
    if (copy_source(dict, rows[i]) < 0) {
      fresh.push_back(rows[i]);
      fresh_pos.push_back(static_cast<Index>(i));
    }
  struct Job {
    size_t traj;
    Index start, K;
  };
  std::vector<Job> jobs;
  for (size_t t = 0; t < trajs.size(); ++t) {
    const Index np = pairs_in(trajs[t].Y.rows(), dict.delays());
    for (Index s = 0; s < np; s += chunk) jobs.push_back(Job{t, s, std::min(chunk, np - s)});
  }
  // Fixed partition: job j belongs to group j % groups whatever the thread count.
  const long groups = std::max<long>(1, std::min<long>(4, static_cast<long>(jobs.size())));
  std::vector<MatX> Gs(static_cast<size_t>(groups)), Hs(static_cast<size_t>(groups));
  const gram::GramKernels& gram_kernels =
      gram::table_for(common::active_isa(common::KernelFamily::Gram));
  parallel_for(groups, threads, [&](long g, int) {
    MatX& Gg = Gs[static_cast<size_t>(g)];
    MatX& Hg = Hs[static_cast<size_t>(g)];
    Gg.setZero(n, n);
    Hg.setZero(static_cast<Index>(fresh.size()), n);
    MatX Zeta, Psi, V, W;
    for (size_t j = static_cast<size_t>(g); j < jobs.size(); j += static_cast<size_t>(groups)) {
      pair_chunk(dict, trajs[jobs[j].traj], fresh, jobs[j].start, jobs[j].K, Zeta, Psi, V, W);
      gram_kernels.accumulate(V.data(), n, V.cols(), Gg.data(), W.data(), W.rows(), Hg.data());
    }
  });
  G = std::move(Gs[0]);
  MatX Hf = std::move(Hs[0]);
  for (size_t g = 1; g < Gs.size(); ++g) {
    G += Gs[g];
    Hf += Hs[g];
  }
  G.triangularView<Eigen::StrictlyUpper>() = G.transpose();
  H.resize(static_cast<Index>(rows.size()), n);
  for (size_t i = 0; i < fresh.size(); ++i) H.row(fresh_pos[i]) = Hf.row(static_cast<Index>(i));
  for (size_t i = 0; i < rows.size(); ++i) {
    const Index src = copy_source(dict, rows[i]);
    if (src >= 0) H.row(static_cast<Index>(i)) = G.row(src);
  }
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
  const Index chunk = std::max(opt.chunk, 2 * n);  // amortise re-factorising R over >= 2n rows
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
    os << "Y: " << out.n_pairs << " snapshot pairs for " << n << " unknowns per row (N = " << N
       << " dictionary terms + m = " << m << " inputs); at least " << n
       << " pairs are needed (add data, lower degree/delays, "
       << "or set alpha > 0)";
    throw InvalidArgument(os.str());
  }
  out.learned_rows = learned_rows(dict, opt.structured);
  // Free fit, alpha = 0: a target row that equals regressor j (delay shift, u_k, constant) has
  // the zero-residual least-squares solution e_j (unique when V has full rank), so it is set
  // directly and only the remaining rows are solved -- same coefficients, less work.
  std::vector<Index> solve_rows, copy_rows;
  for (Index row : out.learned_rows)
    (opt.alpha == 0.0 && copy_source(dict, row) >= 0 ? copy_rows : solve_rows).push_back(row);
  structural_rows(dict, out.A, out.B);
  if (!opt.structured) {
    out.A.setZero();
    out.B.setZero();
  }
  MatX X;
  bool use_qr = opt.solver == Solver::QR;
  MatX G, H;
  if (!use_qr || opt.output_map == OutputMap::LeastSquares)
    accumulate_gram(dict, trajs, solve_rows, opt.chunk, G, H, opt.threads);
  if (!use_qr) {
    // Identically zero regressors (constant channels map to 0 after scaling, e.g. a static
    // base point) make G singular in a harmless way: their H columns are zero too, so a unit
    // pivot gives them zero weight -- the basic solution the QR path would return -- and keeps
    // the fast path. Other dependencies still go to the QR path below.
    MatX Gs = G;
    std::vector<Index> zero_cols;
    for (Index i = 0; i < n; ++i)
      if (G(i, i) == 0.0) zero_cols.push_back(i);
    if (opt.alpha == 0.0)
      for (Index i : zero_cols) Gs(i, i) = 1.0;
    Eigen::LLT<MatX> llt;
    if (solve_normal(Gs, H, opt.alpha, opt.rcond_min, llt, X, out.rcond)) {
      out.solver_used = "cholesky";
      out.rank = n - static_cast<Index>(zero_cols.size());
      if (!zero_cols.empty()) {
        std::ostringstream os;
        os << zero_cols.size() << " regressor column(s) are identically zero (constant channels, "
           << "first at index " << zero_cols.front() << "); their coefficients are set to zero";
        out.warnings.push_back(os.str());
      }
      if (out.rcond < opt.refine_below) {
        refine_normal(dict, trajs, solve_rows, opt, llt, X);
        out.refined = true;
      }
    } else {
      std::ostringstream os;
      os << "the regression is rank deficient or ill-conditioned (Cholesky rcond = " << out.rcond
         << " < " << opt.rcond_min << ", e.g. constant channels or too little excitation); ";
      if (!opt.fallback_to_qr) throw SolverError(os.str() + "use solver='qr' or alpha > 0");
      os << "took the rank-revealing QR path (pass solver='qr' to skip the Cholesky attempt)";
      out.warnings.push_back(os.str());
      use_qr = true;
    }
  }
  if (use_qr) {
    solve_qr(dict, trajs, solve_rows, opt, X, out.rank);
    out.solver_used = "qr";
    if (out.rank < n) {
      std::ostringstream os;
      os << "rank deficient regression: numerical rank " << out.rank << " of " << n
         << " regressors; returned the basic solution (dependent columns get zero weight)";
      out.warnings.push_back(os.str());
    }
  }
  require(X.allFinite(), "fit produced non-finite coefficients; check the data scaling");
  for (Index row : copy_rows) {
    const Index src = copy_source(dict, row);
    out.A.row(row).setZero();
    out.B.row(row).setZero();
    if (src < N)
      out.A(row, src) = 1.0;
    else
      out.B(row, src - N) = 1.0;
  }
  for (size_t i = 0; i < solve_rows.size(); ++i) {
    const Index row = solve_rows[i];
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
