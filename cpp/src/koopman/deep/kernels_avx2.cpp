// AVX2 + FMA build of the dense kernels, selected at run time (detail/deep_kernels.hpp, table_for).
//
// Why: the project builds portable binaries (no -march), which leaves Eigen at SSE2 and its GEMM
// ~5x below what the CPU can do. The ISA region (common/isa_begin.hpp, which explains how it
// keeps this unit's Eigen and standard-library code apart from the portable copies) compiles
// the kernels for AVX2 + FMA; they have internal linkage (kernels_impl.hpp). Nothing from this
// unit runs unless the active ISA is AVX2 or wider.
#define SOFTKOOP_ISA_UNIT 1
#define SOFTKOOP_ISA_UNIT_EIGEN 1
#include "common/isa_begin.hpp"

#include "kernels_impl.hpp"

namespace softkoop::koopman::deep::kernels {

// Without the ISA (another compiler) the unit holds a second baseline build, named as such.
#if SOFTKOOP_ISA_COMPILED
#define SOFTKOOP_DEEP_TABLE_NAME SOFTKOOP_ISA_UNIT_NAME
#else
#define SOFTKOOP_DEEP_TABLE_NAME "baseline"
#endif

template <>
const Table<float>& avx2_table<float>() {
  static const Table<float> t = make_table<float>(SOFTKOOP_DEEP_TABLE_NAME);
  return t;
}
template <>
const Table<double>& avx2_table<double>() {
  static const Table<double> t = make_table<double>(SOFTKOOP_DEEP_TABLE_NAME);
  return t;
}

}  // namespace softkoop::koopman::deep::kernels

#include "common/isa_end.hpp"
