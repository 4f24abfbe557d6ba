// AVX-512 (F, DQ, VL, BW) build of the dense kernels, selected at run time (kernels.hpp).
//
// Same construction as kernels_avx2.cpp (see the reasons there) with Eigen's AVX-512 packets:
// for the grid network's 1616-wide layers Eigen's GEMM is faster with them than with AVX2's
// (twice the width per FMA; figures in benchmarks/results/deep.md).
// Nothing from this unit runs unless cpu_has_avx512() said so.
#include "kernels_baseline_std.hpp"

#if defined(__GNUC__) && !defined(__clang__) && (defined(__x86_64__) || defined(__i386__)) && \
    !defined(__AVX512F__)
#pragma GCC target("avx,avx2,fma,sse3,ssse3,sse4.1,sse4.2,popcnt,avx512f,avx512dq,avx512vl,avx512bw")
// GCC 12 reports false positives inside its own avx512fintrin.h (_mm512_extractf64x4_pd, and
// the _mm512_undefined_pd() pass-through operand of min/max/roundscale).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
// Packets returned by value between functions of this unit only (never across its interface,
// which takes and returns scalars and pointers): the ABI note does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"
#include "../eigen_avx2_macros.hpp"  // the ISA macros Eigen keys its packets on
#define __AVX512F__ 1
#define __AVX512DQ__ 1
#define __AVX512VL__ 1
#define __AVX512BW__ 1
#define SOFTKOOP_DEEP_AVX512_UNIT 1
#endif
#define Eigen softkoop_deep_avx512_eigen

#include "kernels_impl.hpp"

namespace softkoop::koopman::deep::kernels {

#if defined(SOFTKOOP_DEEP_AVX512_UNIT) || defined(__AVX512F__)
#define SOFTKOOP_DEEP_ISA_NAME "avx512"
#else
#define SOFTKOOP_DEEP_ISA_NAME "generic"
#endif

template <>
const Table<float>& avx512_table<float>() {
  static const Table<float> t = make_table<float>(SOFTKOOP_DEEP_ISA_NAME);
  return t;
}
template <>
const Table<double>& avx512_table<double>() {
  static const Table<double> t = make_table<double>(SOFTKOOP_DEEP_ISA_NAME);
  return t;
}

}  // namespace softkoop::koopman::deep::kernels
