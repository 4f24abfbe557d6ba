// AVX2 + FMA build of the dense kernels, selected at run time (kernels.hpp).
//
// Why this shape: the project builds portable binaries (no -march), which leaves Eigen at SSE2
// and its GEMM ~5x below what the CPU can do. `#pragma GCC target` enables AVX2/FMA code
// generation for this unit only, and the ISA macros Eigen keys its packet selection on are
// defined by hand because the pragma does not define them. Eigen's namespace is renamed in
// this unit so that none of its (inline, template) functions compiled for AVX2 can be merged
// with the portable instantiations used elsewhere in the library by the linker; the kernel
// templates themselves have internal linkage (kernels_impl.hpp). Nothing from this unit runs
// unless cpu_has_avx2_fma() said so.
#include "kernels_baseline_std.hpp"

#if defined(__GNUC__) && !defined(__clang__) && (defined(__x86_64__) || defined(__i386__)) && \
    !defined(__AVX2__)
#pragma GCC target("avx,avx2,fma,sse3,ssse3,sse4.1,sse4.2,popcnt")
// Packets returned by value between functions of this unit only (never across its interface,
// which takes and returns scalars and pointers): the ABI note does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"
#include "../eigen_avx2_macros.hpp"  // the ISA macros Eigen keys its packets on
#define SOFTKOOP_DEEP_AVX2_UNIT 1
#endif
#define Eigen softkoop_deep_avx2_eigen

#include "kernels_impl.hpp"

namespace softkoop::koopman::deep::kernels {

#if defined(SOFTKOOP_DEEP_AVX2_UNIT) || defined(__AVX2__)
#define SOFTKOOP_DEEP_ISA_NAME "avx2+fma"
#else
#define SOFTKOOP_DEEP_ISA_NAME "generic"
#endif

template <>
const Table<float>& avx2_table<float>() {
  static const Table<float> t = make_table<float>(SOFTKOOP_DEEP_ISA_NAME);
  return t;
}
template <>
const Table<double>& avx2_table<double>() {
  static const Table<double> t = make_table<double>(SOFTKOOP_DEEP_ISA_NAME);
  return t;
}

}  // namespace softkoop::koopman::deep::kernels
