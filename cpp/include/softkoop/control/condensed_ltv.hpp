#pragma once
// Condensing of an affine time-varying prediction model for real-time iteration MPC
// (docs/estimation.md; python/softkoop/rti.py builds the QP from it).
//
// Model over T stages (scaled coordinates), from a linearisation along a trajectory:
//   z_{k+1} = A_k z_k + B_k u_k + c_k,    y_k = C_k z_k + y0_k,
// with z ∈ R^N, u ∈ R^m, y ∈ R^p. The stacked outputs y_1..y_T are affine in
// U = [u_0; …; u_{T−1}]:  Y = Γ U + s̄. The Markov blocks come from the recursion
//   S_{k+1} = A_k S_k + [0 … B_k … 0],   S_0 = 0,       s_{k+1} = A_k s_k + c_k,  s_0 = z_0,
// Γ block row k = C_{k+1} S_{k+1}, s̄ block k = C_{k+1} s_{k+1} + y0_{k+1}. S_k has only k·m
// non-zero columns (causality), so a stage costs N²·k·m: T² N² m / 2 in all.

#include "softkoop/common/types.hpp"

namespace softkoop::control {

/// Γ (p T, m T), block lower triangular, and the free response s̄ (p T,).
struct LTVPrediction {
  MatX Gamma;
  VecX free;
};

/// Stacked stage matrices: A (T N, N) with A_k in rows [kN, (k+1)N); B (T N, m); c (N, T);
/// C ((T+1) p, N) with C_k in rows [kp, (k+1)p); y0 (p, T+1); z0 (N,). Throws InvalidArgument
/// naming the argument on inconsistent shapes or non-finite entries.
LTVPrediction condense_ltv(CRef<MatX> A, CRef<MatX> B, CRef<MatX> c, CRef<MatX> C, CRef<MatX> y0,
                           CRef<VecX> z0);

}  // namespace softkoop::control
