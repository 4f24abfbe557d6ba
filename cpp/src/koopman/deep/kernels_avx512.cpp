// AVX-512 (F, DQ, VL, BW) build of the dense kernels, selected at run time (detail/deep_kernels.hpp,
// table_for).
//
// Same construction as kernels_avx2.cpp with Eigen's AVX-512 packets: for the grid network's
// wide layers Eigen's GEMM runs faster than with AVX2 (benchmarks/results/deep.md). Nothing from
// this unit runs unless the active ISA is AVX-512.
#define SOFTKOOP_ISA_UNIT 2
#define SOFTKOOP_ISA_UNIT_EIGEN 1
#include "common/isa_begin.hpp"

#include "kernels_impl.hpp"

namespace softkoop::koopman::deep::kernels {

#if SOFTKOOP_ISA_COMPILED
#define SOFTKOOP_DEEP_TABLE_NAME SOFTKOOP_ISA_UNIT_NAME
#else
#define SOFTKOOP_DEEP_TABLE_NAME "baseline"
#endif

template <>
const Table<float>& avx512_table<float>() {
  static const Table<float> t = make_table<float>(SOFTKOOP_DEEP_TABLE_NAME);
  return t;
}
template <>
const Table<double>& avx512_table<double>() {
  static const Table<double> t = make_table<double>(SOFTKOOP_DEEP_TABLE_NAME);
  return t;
}

}  // namespace softkoop::koopman::deep::kernels

#include "common/isa_end.hpp"
