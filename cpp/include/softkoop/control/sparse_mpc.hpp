#pragma once
// Sparse (non-condensed) MPC: the same problem as condensed.hpp with the states kept as
// variables, x = [u_0, z_1, u_1, z_2, …, u_{Nh−1}, z_Nh] (stage-interleaved, so the KKT matrix is
// banded up to the fill-reducing ordering), dynamics as equality constraints
//   z_{i+1} − A z_i − B u_i = 0 (z_0 given),
// cost ½ xᵀPx + qᵀx with P block diagonal (2 CᵀQ_iC, 2R) plus the Δu coupling, and the box /
// Δu / polyhedral rows as one-sided inequalities G x ≤ h.
//
// Solver: Mehrotra predictor–corrector primal–dual interior point. Each iteration factorises
// the quasi-definite KKT matrix [P + Gᵀ(Z/S)G + ρI, Aᵀ; A, −δI] with CHOLMOD LDLᵀ (pattern
// analysed once, numeric refactorisation per iteration). After convergence the active set
// (s_j < z_j) is "polished": the equality-constrained KKT system on it is solved with iterative
// refinement on the unregularised matrix, which recovers the exact minimiser (the answer of the
// dense active-set solver) when the active set is identified correctly; the polished point is
// kept only if it is primal and dual feasible.
//
// Memory and per-iteration work grow linearly with the horizon and with N² (no condensing), so
// this form wins for long horizons and large lifted states, where the condensed build (∝ Nh² N²
// and Nh³ m³) dominates.

#include <memory>
#include <vector>

#include "softkoop/common/types.hpp"
#include "softkoop/control/condensed.hpp"
#include "softkoop/control/qp.hpp"
#include "softkoop/linalg/sparse.hpp"

namespace softkoop::control {

struct SparseMPCSettings {
  double tol = 1e-10;  ///< relative residual / complementarity tolerance of the interior point
  int max_iter = 100;  ///< interior-point iterations
  double reg = 1e-10;  ///< ρ = δ static regularisation of the KKT matrix
  bool polish = true;
};

struct SparseMPCResult {
  VecX U;  ///< (m Nh,) inputs, stage-major (same layout as the dense form)
  QPStatus status = QPStatus::Solved;
  int iterations = 0;
  bool polished = false;
  double primal_residual = 0;  ///< max(‖A x − b‖∞, max(G x − h, 0))
  double dual_residual = 0;    ///< ‖P x + q + Aᵀy + Gᵀz‖∞
  double gap = 0;              ///< sᵀz / n_ineq (0 after polishing)
};

class SparseMPC {
 public:
  SparseMPC(CRef<MatX> A, CRef<MatX> B, CRef<MatX> C, const MPCWeights& w, const MPCConstraints& c,
            Index horizon, SparseMPCSettings settings = {});
  ~SparseMPC();

  /// z0: (N,), reference: (p Nh,) stacked r_1..r_Nh, u_prev: (m,) as in MPCController::solve.
  SparseMPCResult solve(CRef<VecX> z0, CRef<VecX> reference, CRef<VecX> u_prev, bool has_u_prev);

  Index n_state() const { return N_; }
  Index n_inputs() const { return m_; }
  Index n_outputs() const { return p_; }
  Index horizon() const { return Nh_; }
  Index kkt_size() const { return nx_ + ne_; }

 private:
  using Sp = linalg::SparseMatrix;
  using Trip = Eigen::Triplet<double, linalg::SparseIndex>;
  Index u_index(Index i) const { return i * (m_ + N_); }
  Index z_index(Index i) const { return (i - 1) * (m_ + N_) + m_; }  // z_i, i ≥ 1
  Sp assemble(const VecX& w) const;  // lower triangle of the regularised KKT matrix
  bool polish(const Sp& G, const VecX& q, const VecX& beq, const VecX& h, const VecX& s,
              const VecX& zd, VecX& x);

  Index N_, m_, p_, Nh_, nx_, ne_;
  SparseMPCSettings settings_;
  MatX A_, B_, C_, Q_, QN_, Rdu_, E_, F_;
  VecX b_;
  bool has_rdu_;
  Sp P_, Aeq_, G_;               // G_: all one-sided rows; h depends on z0, u_prev
  std::vector<Trip> base_trip_;  // P + ρI, Aeq, −δI (lower triangle)
  struct Pair {
    linalg::SparseIndex r, c;
    double g;
    Index row;
  };
  std::vector<Pair> gwg_;  // structure of Gᵀ W G (lower triangle)
  // Description of the rows of G_ to build h: kind 0 = constant bound, 1 = Δu stage 0
  // (± u_prev), 2 = polyhedral stage 0 (b − E z0).
  struct RowInfo {
    int kind;
    int k;
    double sign;
    double value;
  };
  std::vector<RowInfo> rows_;
  std::unique_ptr<linalg::CholeskyFactor> kkt_;
};

}  // namespace softkoop::control
