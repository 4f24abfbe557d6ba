#pragma once
// Dense-form (condensed) MPC problem data, docs/theory/control.md §1, thesis §4.3.1.
//
// Model (scaled coordinates): z_{i+1} = A z_i + B u_i, y_i = C z_i; z ∈ R^N, u ∈ R^m, y ∈ R^p.
// Decision variable U = [u_0; …; u_{Nh−1}] ∈ R^{m·Nh} (stage-major). Cost
//   J = Σ_{i=1..Nh} (y_i − r_i)ᵀ Q_i (y_i − r_i) + Σ_{i=0..Nh−1} u_iᵀ R u_i
//       + Σ_{i=0..Nh−1} Δu_iᵀ R_Δ Δu_i,          Δu_0 = u_0 − u_prev, Δu_i = u_i − u_{i−1},
// with Q_i = Q (i < Nh) and Q_Nh = Q_terminal, condenses to J = ½ Uᵀ H U + fᵀ U + const with
//   H = 2 (Γᵀ Q̄ Γ + R̄ + Dᵀ R̄_Δ D)             (built once),
//   f = M₁ z₀ + M₂ r̄ + M₃ u_prev               (per step),
//   M₁ = 2 Γᵀ Q̄ Φ, M₂ = −2 Γᵀ Q̄, M₃ = −2 Dᵀ R̄_Δ E₀.
// Φ stacks the output Markov blocks C Aⁱ (i = 1..Nh) and Γ is block lower-triangular Toeplitz in
// C A^{i−j−1} B; both come from the recursion P_{k+1} = P_k A, P_0 = C, so Aⁱ (N × N) and the
// stacked prediction matrix Ā are never formed.
//
// Constraint rows (stage-major: stage i holds [box m | Δu m | polyhedral c], absent groups
// skipped) so that shifting the working set by one stage is an index shift:
//   box:         u_min ≤ u_i ≤ u_max
//   Δu:          −du_max ≤ u_i − u_{i−1} ≤ du_max   (i = 0 against u_prev, dropped if unknown)
//   polyhedral:  E z_i + F u_i ≤ b  (eq. 4.5d) ⇒ Σ_{j<i} E A^{i−1−j} B u_j + F u_i ≤ b − E Aⁱ z₀.

#include <vector>

#include "softkoop/common/types.hpp"
#include "softkoop/control/qp.hpp"

namespace softkoop::control {

/// Cost weights (scaled output/input coordinates). Q, Q_terminal: (p, p) symmetric PSD;
/// R: (m, m) symmetric PD; R_delta: (m, m) symmetric PSD or empty (no Δu cost).
struct MPCWeights {
  MatX Q, Q_terminal, R, R_delta;
};

/// Constraint description. Empty vectors / zero-row matrices mean "absent".
/// u_min, u_max: (m,) (±inf entries allowed); du_max: (m,) ≥ 0 (inf allowed);
/// E: (c, N), F: (c, m), b: (c,).
struct MPCConstraints {
  VecX u_min, u_max, du_max;
  MatX E, F;
  VecX b;
};

/// The condensed problem: everything that does not depend on z₀, r, u_prev.
struct CondensedMPC {
  Index N = 0, m = 0, p = 0, horizon = 0;
  MatX H;               ///< (m Nh, m Nh)
  MatX M1, M2, M3;      ///< (m Nh, N), (m Nh, p Nh), (m Nh, m)
  SparseRows G;         ///< (n_c, m Nh) constraint rows, stage-major
  VecX lower0, upper0;  ///< constant parts of the bounds (n_c,)
  MatX Psi;             ///< (c Nh, N): E Aⁱ stacked; polyhedral upper bound is b − Psi_i z₀
  Index rows_per_stage = 0, box_offset = -1, du_offset = -1, poly_offset = -1, n_poly = 0;

  Index n_variables() const { return m * horizon; }
  Index n_constraints() const { return G.rows(); }
  /// f = M₁ z₀ + M₂ r̄ + M₃ u_prev; r: (p Nh,) stacked references r_1..r_Nh.
  void linear_term(CRef<VecX> z0, CRef<VecX> r, CRef<VecX> u_prev, Eigen::Ref<VecX> f) const;
  /// Bounds for this step; has_u_prev = false removes the first Δu rows (±inf).
  void bounds(CRef<VecX> z0, CRef<VecX> u_prev, bool has_u_prev, Eigen::Ref<VecX> lower,
              Eigen::Ref<VecX> upper) const;
  /// Map a working set of the previous step one stage forward (rows of stage 0 drop out).
  std::vector<ActiveRow> shift(const std::vector<ActiveRow>& active) const;
};

/// Build the condensed problem. A: (N, N), B: (N, m), C: (p, N); horizon ≥ 1.
/// Throws InvalidArgument naming the argument on shape, symmetry, sign or finiteness errors.
CondensedMPC condense(CRef<MatX> A, CRef<MatX> B, CRef<MatX> C, const MPCWeights& w,
                      const MPCConstraints& c, Index horizon);

}  // namespace softkoop::control
