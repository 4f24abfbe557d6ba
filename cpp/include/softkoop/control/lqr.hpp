#pragma once
// Discrete-time LQR (docs/theory/control.md §3, thesis §4.4.3).
//
// DARE:  P = Aᵀ P A − Aᵀ P B (R + Bᵀ P B)⁻¹ Bᵀ P A + Q,   K = (R + Bᵀ P B)⁻¹ Bᵀ P A,
// so that u = −K z minimises Σ zᵀQz + uᵀRu for z⁺ = A z + B u.
//
// Solved by the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin & Wang 2004):
// A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q and
//   A_{k+1} = A_k (I + G_k H_k)⁻¹ A_k
//   G_{k+1} = G_k + A_k (I + G_k H_k)⁻¹ G_k A_kᵀ
//   H_{k+1} = H_k + A_kᵀ H_k (I + G_k H_k)⁻¹ A_k,
// H_k → P quadratically when (A, B) is stabilisable and (Q^{1/2}, A) detectable (each step
// doubles the horizon of the underlying Riccati recursion). Cost ≈ 15 N³ flops per step.

#include "softkoop/common/types.hpp"

namespace softkoop::control {

struct DARESettings {
  int max_iter = 100;  ///< doubling steps (2^k horizon); 60+ only for nearly unstabilisable pairs
  double tol = 1e-13;  ///< stop when ‖H_{k+1} − H_k‖_max ≤ tol ‖H_{k+1}‖_max or ‖A_k‖_max < 1e-13
};

struct DAREResult {
  MatX P;  ///< (N, N) stabilising solution, symmetric PSD
  MatX K;  ///< (m, N) optimal gain, u = −K z
  int iterations = 0;
  double residual = 0;             ///< ‖DARE(P)‖_F / max(1, ‖P‖_F)
  double closed_loop_radius = -1;  ///< spectral radius of A − B K (−1 if not computed)
};

/// PBH test: for every distinct eigenvalue λ of A with |λ| ≥ 1 − margin the smallest singular
/// value of [(A − λI)/max(‖A‖_F, |λ|), B/‖B‖_F] exceeds tol (each block scaled by its own norm:
/// the answer does not change when A or B is scaled). Costs an eigen-decomposition plus one SVD
/// per distinct unstable eigenvalue.
bool is_stabilizable(CRef<MatX> A, CRef<MatX> B, double tol = 1e-9, double margin = 1e-10);

/// Solve the DARE. A: (N, N), B: (N, m), Q: (N, N) symmetric PSD, R: (m, m) symmetric PD.
/// check_stabilizable runs the PBH test first (O(N³), an eigen-decomposition) and raises
/// InvalidArgument("(A, B) is not stabilisable ...") on failure. The closed-loop spectral radius
/// is always checked (reported when compute_radius). If the doubling misses the stabilising
/// solution (an unstable mode of A unobservable through Q^{1/2}), a stabilising gain from the
/// doubling on Q + δI starts Hewer's Newton iteration (Stein equations by Smith doubling), which
/// converges to it; an unobservable eigenvalue on the unit circle has no stabilising solution and
/// raises InvalidArgument. Throws SolverError if nothing converges or the gain does not stabilise.
DAREResult solve_dare(CRef<MatX> A, CRef<MatX> B, CRef<MatX> Q, CRef<MatX> R,
                      bool check_stabilizable = true, bool compute_radius = false,
                      DARESettings settings = {});

}  // namespace softkoop::control
