#pragma once
// EDMD with control and delays (docs/theory/koopman.md §3, thesis eq. 2.11-2.13).
//
// Snapshot pairs (psi(zeta_k), u_k) -> psi(zeta_{k+1}) are formed inside each trajectory only,
// for k = d .. T_i - 2, and the regression (eq. 2.13 with Tikhonov alpha)
//     min_K  sum_k || w_k - K v_k ||^2 + alpha ||K||_F^2,   v_k = [psi(zeta_k); u_k],  K = [A B]
// is solved row by row from Gram matrices G = sum v v^T and H = sum w v^T accumulated chunk by
// chunk, so memory is O((N + m)^2) whatever the number of samples:
//  * Solver::Cholesky: LL^T of G + alpha I (normal equations). If the factorisation fails or its
//    reciprocal condition estimate is below `rcond_min`, the fit warns and, with
//    `fallback_to_qr`, redoes the pass with the QR path instead of returning garbage. Between
//    `rcond_min` and `refine_below` the solution is refined with data residuals (see edmd.cpp).
//  * Solver::QR: the data matrix [V^T | W^T] is compressed chunk by chunk with Householder QR into
//    an (n x n) triangle R and Q^T W^T (same least-squares problem, O(n^2) memory), and the small
//    problem min ||R X - Q^T W^T|| is solved by SuiteSparseQR, which reveals the rank (basic
//    solution: coefficients of dependent columns are zero). Conditioning is that of V, not V V^T.
// Structured fit (Bruder; default): rows of [A B] that produce delayed coordinates are exact
// shifts and the constant row is exact; only the rows predicting y_{k+1} and the extra
// (monomial / RBF) terms are learned. Free fit: every row is learned; with alpha = 0 a row
// whose target equals a regressor has the zero-residual solution e_j, set directly.
// C: selection [I_p 0] (zeta starts with y_k) or least squares on psi (eq. 2.11).

#include <Eigen/Core>
#include <algorithm>
#include <string>
#include <vector>

#include "softkoop/common/types.hpp"
#include "softkoop/koopman/dictionary.hpp"

namespace softkoop::koopman {

using TrajectoryMap = Eigen::Map<const RowMatX>;

/// One trajectory, numpy layout: Y (T, p) and U (T, m) row-major; Y[k], U[k] at the same
/// instant (the last input is unused). Views, not copies.
struct Trajectory {
  TrajectoryMap Y;
  TrajectoryMap U;
};

enum class Solver { Cholesky, QR };
enum class OutputMap { Select, LeastSquares };

struct EdmdOptions {
  double alpha = 0.0;      ///< Tikhonov weight (same convention as pykoop.Edmd)
  bool structured = true;  ///< exact shift/constant rows (true) or every row learned
  Solver solver = Solver::Cholesky;
  OutputMap output_map = OutputMap::Select;
  bool fallback_to_qr = true;  ///< Cholesky: redo with QR when G is singular / ill-conditioned
  double rcond_min = 1e-12;    ///< Cholesky: reciprocal condition below this counts as singular
  double refine_below = 1e-7;  ///< Cholesky: refine from the data when rcond(G) is below this
  int refine_steps = 1;        ///< refinement passes (each one extra pass over the data)
  Index chunk = 2048;          ///< samples lifted at once (bounds the working memory)
  int threads = 0;             ///< Gram accumulation threads (<= 0: all cores); results do not
                               ///< depend on it (fixed partition of the chunks, fixed sum order)
};

/// Result of a fit. A (N, N), B (N, m), C (p, N) in scaled coordinates.
struct EdmdResult {
  MatX A, B, C;
  std::vector<Index> learned_rows;  ///< rows of [A B] that were regressed
  Index n_pairs = 0;                ///< snapshot pairs used
  Index n_regressors = 0;           ///< N + m
  Index rank = 0;      ///< numerical rank (QR path) or n minus identically zero columns (Cholesky)
  double rcond = 0.0;  ///< Cholesky reciprocal condition estimate (0 if not computed)
  std::string solver_used;  ///< "cholesky" or "qr"
  bool refined = false;     ///< Cholesky solution was refined from the data residual
  std::vector<std::string> warnings;
};

/// Rows of [A B] a fit learns (structured: y_{k+1} rows and extra terms; free: all N).
std::vector<Index> learned_rows(const Dictionary& dict, bool structured);

/// A, B with the exact Bruder shift rows and the constant row filled in, the learned rows zero.
void structural_rows(const Dictionary& dict, MatX& A, MatX& B);

/// Number of snapshot pairs a trajectory of T samples yields (T - 1 - d, or 0).
inline Index pairs_in(Index T, Index delays) { return T - 1 - delays > 0 ? T - 1 - delays : 0; }

/// Calls fn(V, W) for consecutive chunks of pairs of one trajectory: V = [psi_k; u_k]
/// ((N + m) x K), W = psi_{k+1} restricted to `rows` (|rows| x K). Used by batch and online fits.
template <class Fn>
void for_each_pair_chunk(const Dictionary& dict, const Trajectory& traj,
                         const std::vector<Index>& rows, Index chunk, Fn&& fn);

/// Validate trajectories against the dictionary (widths, lengths >= d + 2, finiteness); errors
/// name the trajectory and sample index. Returns the total number of pairs.
Index check_trajectories(const Dictionary& dict, const std::vector<Trajectory>& trajs);

/// Gram matrices of the regression restricted to `rows`: G (n x n, full symmetric), H (r x n).
/// Target rows that are exact copies of a regressor (delay shifts, u_k, the constant) are
/// taken from G instead of being accumulated; the rest is accumulated over a fixed partition
/// of the chunks on `threads` threads and summed in a fixed order (thread-count independent).
void accumulate_gram(const Dictionary& dict, const std::vector<Trajectory>& trajs,
                     const std::vector<Index>& rows, Index chunk, MatX& G, MatX& H,
                     int threads = 1);

/// For target row `row` of psi_{k+1}: the index in v_k = [psi_k; u_k] it always equals
/// (Bruder shift structure), or -1 if it is genuinely new (y_{k+1}, monomials, RBFs).
Index copy_source(const Dictionary& dict, Index row);

/// Fill V ((N + m) x K) and W (|rows| x K) for pairs start .. start + K - 1 of a trajectory.
void pair_chunk(const Dictionary& dict, const Trajectory& traj, const std::vector<Index>& rows,
                Index start, Index K, MatX& Zeta, MatX& Psi, MatX& V, MatX& W);

/// Identify (A, B, C) from trajectories (scaled coordinates).
EdmdResult fit_edmd(const Dictionary& dict, const std::vector<Trajectory>& trajs,
                    const EdmdOptions& opt);

// ---------------------------------------------------------------------------------------------

template <class Fn>
void for_each_pair_chunk(const Dictionary& dict, const Trajectory& traj,
                         const std::vector<Index>& rows, Index chunk, Fn&& fn) {
  const Index n_pairs = pairs_in(traj.Y.rows(), dict.delays());
  chunk = chunk < 1 ? 1 : chunk;
  MatX Zeta, Psi, V, W;
  for (Index start = 0; start < n_pairs; start += chunk) {
    pair_chunk(dict, traj, rows, start, std::min(chunk, n_pairs - start), Zeta, Psi, V, W);
    fn(V, W);
  }
}

}  // namespace softkoop::koopman
