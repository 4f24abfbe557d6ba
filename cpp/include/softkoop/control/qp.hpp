#pragma once
// Dense strictly convex QP solver for condensed MPC (docs/theory/control.md §2):
//
//     minimise   ½ xᵀ H x + fᵀ x      subject to   lower ≤ G x ≤ upper   (row-wise, ±inf allowed)
//
// H (n × n, symmetric positive definite) and G (n_c × n) are fixed for the lifetime of the
// solver; f, lower and upper change from call to call (the receding-horizon situation). So the
// expensive parts are done once in the constructor: the Cholesky factor H = L Lᵀ, H⁻¹Gᵀ and the
// dual Hessian S = G H⁻¹ Gᵀ (n_c × n_c).
//
// Method: dual active set (the family of Goldfarb–Idnani 1983 and DAQP, Arnström et al. 2022).
// With signed multipliers λ (λ_i > 0: row i at its upper bound, λ_i < 0: at its lower bound) the
// KKT conditions are H x + f + Gᵀλ = 0, so every dual iterate gives a primal point
// x(λ) = x_u − H⁻¹Gᵀλ with x_u = −H⁻¹f the unconstrained minimiser (the fast path). For a working
// set W the dual stationary point solves S_WW λ_W = G_W x_u − b_W; a small LDLᵀ factor of S_WW is
// updated when a row enters (bordering) or leaves (rank-one update). The iteration keeps λ dual
// feasible, adds the most violated row and stops when x(λ) is primal feasible; an unbounded dual
// ray proves primal infeasibility. A warm start is just an initial working set with λ = 0 (always
// dual feasible), typically the shifted active set of the previous MPC step.
//
// Second method, for QPs whose active set changes a lot from one call to the next (noisy
// measurements driving many inputs onto their bounds): the primal-dual active-set strategy
// (Hintermüller, Ito & Kunisch 2002, a semismooth Newton method). Each iteration fixes a whole
// working set at once, solves the equality-constrained problem on it and then moves every row
// whose multiplier has the wrong sign out of W and every violated row into it, so a change of
// many rows costs a few linear solves instead of one dual iteration per row. The solve uses the
// smaller of two systems: the dual one S_WW λ_W = G_W x_u − b_W (|W| × |W|), or, when every
// working row bounds one variable (boxes), the primal one H_FF x_F = −f_F − H_FW x_W on the free
// variables. It stops when x is primal feasible and every multiplier has its sign, the same
// optimality test as the dual method. The exchange may cycle on a general H: when the number of
// infeasible rows stops falling, when the working set is dependent, or at its iteration limit,
// the dual active-set method finishes from the best working set the exchange met.
//
// The iteration itself works in preallocated workspace (sized in the constructor); solve_into()
// allocates only for the reported KKT residuals and when `out` has to grow.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <vector>

#include "softkoop/common/types.hpp"

namespace softkoop::control {

/// Row-major sparse constraint matrix (cheap G x for box / Δu rows, general rows allowed).
using SparseRows = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;

enum class QPStatus : int {
  Solved = 0,          ///< KKT conditions hold to the tolerances
  Infeasible = 1,      ///< the constraint set is empty (dual ray found, or lower > upper)
  IterationLimit = 2,  ///< max_iter working-set changes without convergence; x is the last iterate
};

const char* to_string(QPStatus s);

/// Signed working-set entry: row index and side (+1 upper bound active, −1 lower bound active).
struct ActiveRow {
  int row = 0;
  int side = 1;
};

enum class QPMethod : int {
  DualActiveSet = 0,        ///< one working-set change per iteration (Goldfarb–Idnani family)
  PrimalDualActiveSet = 1,  ///< whole working sets per iteration; the dual method as fallback
};

struct QPSettings {
  QPMethod method = QPMethod::DualActiveSet;
  int max_iter = 2000;        ///< limit on working-set changes (adds + removes)
  int pdas_max_iter = 30;     ///< limit on primal-dual active-set iterations before the fallback
  double primal_tol = 1e-10;  ///< accepted violation of a row, divided by the row's 2-norm
  double dual_tol = 1e-13;    ///< multipliers of the wrong sign smaller than this count as zero
  double pivot_tol = 1e-12;   ///< relative LDLᵀ pivot below which a row is linearly dependent
};

/// KKT residuals (infinity norms) of a QP solution (x, λ).
struct KKTResiduals {
  double stationarity = 0;     ///< ‖H x + f + Gᵀλ‖∞
  double primal = 0;           ///< max(0, G x − upper, lower − G x)
  double dual = 0;             ///< largest multiplier of the wrong sign
  double complementarity = 0;  ///< max_i |λ_i| · distance of G_i x to the bound λ_i pushes on
};

struct QPResult {
  VecX x;       ///< (n,) minimiser (last iterate unless Solved)
  VecX lambda;  ///< (n_c,) signed multipliers (0 for inactive rows)
  QPStatus status = QPStatus::Solved;
  int iterations = 0;             ///< working-set changes (dual) + linear solves (primal-dual)
  bool fallback = false;          ///< the primal-dual method gave up; the dual method solved
  std::vector<ActiveRow> active;  ///< final working set (use as the next warm start)
  KKTResiduals kkt;
  double objective = 0;  ///< ½ xᵀHx + fᵀx
};

class DenseQP {
 public:
  /// H: (n, n) symmetric positive definite (NotPositiveDefinite otherwise); G: (n_c, n), n_c ≥ 0.
  DenseQP(CRef<MatX> H, const SparseRows& G, QPSettings settings = {});
  DenseQP(CRef<MatX> H, CRef<MatX> G, QPSettings settings = {});

  /// Solve for the linear term f (n,) and bounds lower/upper (n_c,), entries may be ±inf.
  /// warm_start: initial working set (rows with infinite bounds on the named side are ignored).
  QPResult solve(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper,
                 const std::vector<ActiveRow>& warm_start = {});
  /// Same, writing into `out` (re-uses its storage: no allocation in steady state).
  void solve_into(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper,
                  const std::vector<ActiveRow>& warm_start, QPResult& out);

  /// −H⁻¹ f with the cached factor (the unconstrained minimiser).
  VecX unconstrained(CRef<VecX> f) const;
  /// KKT residuals of (x, λ) for this H, G and the given f, bounds.
  KKTResiduals residuals(CRef<VecX> x, CRef<VecX> lambda, CRef<VecX> f, CRef<VecX> lower,
                         CRef<VecX> upper) const;

  Index n() const { return n_; }
  Index n_constraints() const { return nc_; }
  const MatX& hessian() const { return H_; }
  const SparseRows& constraints() const { return G_; }
  QPSettings& settings() { return settings_; }

 private:
  void init();
  // LDLᵀ of S restricted to the working set, in working-set order.
  bool ldl_append(int row);  // false if the row is linearly dependent on W
  void ldl_remove(int pos);
  void ldl_solve(Eigen::Ref<VecX> rhs) const;  // in place, size q_
  // Primal-dual active set from `warm_start`; false (out untouched but iterations, pd_best_ the
  // best working set) if it gives up. Expects xu_ and gxu_ computed for this f.
  bool solve_pdas(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper,
                  const std::vector<ActiveRow>& warm_start, QPResult& out);
  void finish(CRef<VecX> f, CRef<VecX> lower, CRef<VecX> upper, QPResult& out) const;

  Index n_ = 0, nc_ = 0;
  QPSettings settings_;
  MatX H_;
  Eigen::LLT<MatX> llt_;
  SparseRows G_;
  VecX row_norm_;
  MatX S_;       // G H⁻¹ Gᵀ (n_c × n_c)
  MatX HinvGt_;  // H⁻¹ Gᵀ (n × n_c)

  // Workspace.
  int q_ = 0;  // working-set size
  std::vector<int> ws_row_, ws_side_;
  std::vector<char> in_ws_;
  MatX L_;  // unit lower triangular, leading q_ × q_ used
  VecX D_, lam_, lam_star_, rhs_, tmp_, gxu_, gx_, xu_;
  // Primal-dual workspace: per-row side in W (0 = free), the column a one-variable row bounds
  // (−1 otherwise) and its coefficient, the working rows, the reduced system and its solution.
  std::vector<signed char> pd_side_, pd_next_, pd_best_;
  std::vector<ActiveRow> pd_warm_;  // the dual method's start after a primal-dual give-up
  std::vector<int> simple_col_, pd_rows_, pd_free_, col_row_;
  VecX simple_val_, pd_lam_, pd_x_, pd_hx_, pd_rhs_;
  MatX pd_M_;
};

}  // namespace softkoop::control
