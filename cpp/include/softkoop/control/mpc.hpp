#pragma once
// Receding-horizon dense-form MPC: the condensed problem (condensed.hpp) plus the dual
// active-set QP (qp.hpp) on the Cholesky factor of H computed once. Each step builds
// f = M₁z₀ + M₂r̄ + M₃u_prev and the bounds, warm-starts the QP from the previous working set
// shifted by one stage, and solves. All quantities are in the model's scaled coordinates.

#include <vector>

#include "softkoop/control/condensed.hpp"
#include "softkoop/control/qp.hpp"

namespace softkoop::control {

class MPCController {
 public:
  MPCController(CondensedMPC problem, QPSettings settings = {});

  /// Solve the step problem. z0: (N,); reference: (p Nh,) stacked r_1..r_Nh; u_prev: (m,)
  /// the input applied at the previous step (used by the Δu cost, and by the first Δu rows when
  /// has_u_prev). warm_start = true re-uses the shifted working set of the previous call.
  const QPResult& solve(CRef<VecX> z0, CRef<VecX> reference, CRef<VecX> u_prev, bool has_u_prev,
                        bool warm_start = true);
  /// Forget the stored working set (cold start next time).
  void reset() { warm_.clear(); }

  const CondensedMPC& problem() const { return problem_; }
  DenseQP& qp() { return qp_; }
  const QPResult& last() const { return result_; }
  const VecX& last_f() const { return f_; }
  const VecX& last_lower() const { return lower_; }
  const VecX& last_upper() const { return upper_; }

 private:
  CondensedMPC problem_;
  DenseQP qp_;
  std::vector<ActiveRow> warm_;
  QPResult result_;
  VecX f_, lower_, upper_;
};

/// Record of a closed-loop receding-horizon run on the model itself (benchmarks, tests).
struct RecedingHorizonLog {
  MatX u;                ///< (m, steps) applied inputs u_0 of each step
  MatX f, lower, upper;  ///< (n, steps), (n_c, steps): the QP data of every step
  MatX solutions;        ///< (n, steps) full QP minimisers
  VecX solve_seconds;    ///< (steps,) wall time of qp solve (f/bounds build excluded)
  VecX step_seconds;     ///< (steps,) wall time of the whole step (build + solve)
  std::vector<int> status, iterations;
};

/// Run `steps` receding-horizon steps: z ← A_plant z + B_plant u_0 (+ disturbance column k if
/// given, (N, steps)). references: (p Nh, steps), one stacked reference per step. u_prev0: (m,).
RecedingHorizonLog run_receding_horizon(MPCController& mpc, CRef<MatX> A_plant, CRef<MatX> B_plant,
                                        CRef<VecX> z0, CRef<MatX> references, CRef<VecX> u_prev0,
                                        bool has_u_prev, Index steps, CRef<MatX> disturbance);

}  // namespace softkoop::control
