#pragma once
// EDMD's Gram products, G += V Vᵀ (lower triangle) and H += W Vᵀ, once per ISA: a portable
// build (gram_kernels_baseline.cpp) and an AVX2 + FMA build of Eigen (gram_kernels_avx2.cpp),
// picked at run time with table_for. Why: the library is built portable (no -march), which
// leaves Eigen's matrix products at SSE2; these two products are most of an EDMD fit (60 000
// pairs × 57 regressors at the thesis size). Raw pointers, column-major, so nothing of the AVX2
// unit's Eigen (a renamed namespace) crosses the interface. Results differ between the builds
// by ordinary round-off (FMA, another blocking), never by more.

#include <cstddef>  // not types.hpp: it includes Eigen, which the AVX2 unit must include renamed

namespace softkoop::common {
enum class Isa;  // softkoop/common/isa.hpp (not included: the ISA unit includes this header)
}  // namespace softkoop::common

namespace softkoop::koopman::gram {

struct GramKernels {
  const char* name;
  /// G (n × n, leading dimension n) lower triangle += V Vᵀ for V (n × K); if nw > 0, also
  /// H (nw × n) += W Vᵀ for W (nw × K).
  void (*accumulate)(const double* V, std::ptrdiff_t n, std::ptrdiff_t K, double* G,
                     const double* W, std::ptrdiff_t nw, double* H);
};

const GramKernels& baseline_table();
/// nullptr if this compiler did not produce the AVX2 build.
const GramKernels* avx2_table();
/// The widest build at or below `isa` (the caller checks that the CPU runs it).
const GramKernels& table_for(common::Isa isa);

}  // namespace softkoop::koopman::gram
