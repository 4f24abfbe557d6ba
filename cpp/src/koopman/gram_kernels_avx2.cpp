// AVX2 + FMA build of EDMD's Gram products (gram_kernels.hpp). Same construction as the deep
// kernels' AVX2 unit (deep/kernels_avx2.cpp, see the reasons there): the standard headers first
// at the baseline ISA, then a target pragma, Eigen's ISA macros defined by hand (the pragma does
// not define them) and Eigen's namespace renamed, so that no Eigen function compiled here for
// AVX2 can be merged by the linker with the portable instantiations elsewhere.
#include "deep/kernels_baseline_std.hpp"

#include "gram_kernels.hpp"

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(__AVX2__)
#pragma GCC target("avx,avx2,fma,sse3,ssse3,sse4.1,sse4.2,popcnt")
#pragma GCC diagnostic ignored "-Wpsabi"  // packets stay inside this unit
#include "eigen_avx2_macros.hpp"  // the ISA macros Eigen keys its packets on
#define SOFTKOOP_GRAM_AVX2_UNIT 1
#endif
#define Eigen softkoop_gram_avx2_eigen
#include <Eigen/Core>

namespace softkoop::koopman::gram {

bool avx2_available() {
#if defined(SOFTKOOP_GRAM_AVX2_UNIT) || defined(__AVX2__)
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

void accumulate_avx2(const double* V, std::ptrdiff_t n, std::ptrdiff_t K, double* G, const double* W,
                     std::ptrdiff_t nw, double* H) {
  using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic>;
  const Eigen::Map<const Mat> v(V, n, K);
  Eigen::Map<Mat> g(G, n, n);
  g.selfadjointView<Eigen::Lower>().rankUpdate(v);
  if (nw > 0) Eigen::Map<Mat>(H, nw, n).noalias() += Eigen::Map<const Mat>(W, nw, K) * v.transpose();
}

}  // namespace softkoop::koopman::gram
