#pragma once
// EDMD's Gram products, G += V Vᵀ (lower triangle) and H += W Vᵀ, in an AVX2 + FMA build of
// Eigen (gram_kernels_avx2.cpp), picked at run time. Why: the library is built portable (no
// -march), which leaves Eigen's matrix products at SSE2; these two products are most of an EDMD
// fit (60 000 pairs × 57 regressors at the thesis size). Raw pointers, column-major, so nothing
// of the AVX2 unit's Eigen (a renamed namespace) crosses the interface. Results differ from the
// SSE2 products by ordinary round-off (FMA, another blocking), never by more.

#include <cstddef>  // not types.hpp: it includes Eigen, which the AVX2 unit must include renamed

namespace softkoop::koopman::gram {

/// True if this CPU and build can run the AVX2 + FMA products.
bool avx2_available();

/// G (n × n, leading dimension n) lower triangle += V Vᵀ for V (n × K); if nw > 0, also
/// H (nw × n) += W Vᵀ for W (nw × K). Call only if avx2_available().
void accumulate_avx2(const double* V, std::ptrdiff_t n, std::ptrdiff_t K, double* G, const double* W,
                     std::ptrdiff_t nw, double* H);

}  // namespace softkoop::koopman::gram
