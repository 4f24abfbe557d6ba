// Portable build of EDMD's Gram products (gram_kernels.hpp) and the choice among the builds.
#include "gram_kernels.hpp"
#include "gram_kernels_impl.hpp"
#include "softkoop/common/isa.hpp"

namespace softkoop::koopman::gram {

namespace {

constexpr GramKernels kBaseline{"baseline", &accumulate_impl};

}  // namespace

const GramKernels& baseline_table() { return kBaseline; }

const GramKernels& table_for(common::Isa isa) {
  if (isa >= common::Isa::Avx2)
    if (const GramKernels* t = avx2_table()) return *t;
  return kBaseline;
}

}  // namespace softkoop::koopman::gram
