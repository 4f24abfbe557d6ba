// AVX2 + FMA build of EDMD's Gram products (gram_kernels.hpp), in an ISA region
// (common/isa_begin.hpp explains how its Eigen stays apart from the portable one).
#include "gram_kernels.hpp"

#define SOFTKOOP_ISA_UNIT 1
#define SOFTKOOP_ISA_UNIT_EIGEN 1
#include "common/isa_begin.hpp"
#if SOFTKOOP_ISA_COMPILED
#include "gram_kernels_impl.hpp"

namespace softkoop::koopman::gram {
namespace {

constexpr GramKernels kAvx2{SOFTKOOP_ISA_UNIT_NAME, &accumulate_impl};

}  // namespace
}  // namespace softkoop::koopman::gram
#endif  // SOFTKOOP_ISA_COMPILED
#include "common/isa_end.hpp"

namespace softkoop::koopman::gram {
#if SOFTKOOP_ISA_COMPILED
const GramKernels* avx2_table() { return &kAvx2; }
#else
const GramKernels* avx2_table() { return nullptr; }
#endif
}  // namespace softkoop::koopman::gram
