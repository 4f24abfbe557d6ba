#pragma once
// The implicit stepper's stage rotation Q = R(scale·ω)·Q₀ over all elements of a rod, out of
// place (docs/implicit.md, "Stage state").

namespace softkoop::rod {

/// Q ← R(scale·ω)·Q₀ for the ne elements of a rod, R(u) = exp(−[u]×) the Rodrigues rotation of
/// detail/rod_rotation_kernels.hpp rotate_in_place. Structure-of-arrays layout of a Rod: q0 and
/// q are 9 rows of ne (row 3a + b holds Q_ab of every element), w 3 rows of ne [rad/s]; scale
/// [s]; `scratch` holds 2·ne doubles. q must not alias q0 or w.
///
/// The implicit stages rotate by up to a few tenths of a radian per element (large steps of a
/// fast-turning arm), beyond the explicit kernels' series (θ² < 1e-4), which send such elements
/// to the scalar sin/cos path one at a time. Here sin θ/θ and (1 − cos θ)/θ² are Taylor
/// polynomials of degree 8 in θ² for θ < 1 (truncation below 1e-17 relative), evaluated for all
/// elements in loops the compiler vectorises; elements with θ ≥ 1 take the closed form (a
/// non-finite ω gives a non-finite rotation either way, which the Newton loop detects). The
/// result differs from rotate_in_place by its angle regularisation (|ω| + 1e-14, a relative
/// bias of about scale·1e-14) plus a few ulp.
void rotate_stage(const double* q0, const double* w, int ne, double scale, double* q,
                  double* scratch);

}  // namespace softkoop::rod
