// AVX2 build of the rod kernels (rod_kernels_impl.hpp), 4 elements per instruction. Selected at
// run time (rod_isa.cpp, table_for) only when the active ISA is AVX2 or wider. The ISA region
// (common/isa_begin.hpp) enables the instructions for the kernel templates of this unit only;
// they have internal linkage and the unit instantiates no Eigen or standard-library templates.
// Fused multiply-adds exactly where the scalar reference path has them (series::fmadd), none
// contracted implicitly: results stay bit-identical to the scalar path.
#include <cmath>
#include <immintrin.h>

#include "rod_kernel_table.hpp"

#define SOFTKOOP_ISA_UNIT 1
#include "common/isa_begin.hpp"
#if SOFTKOOP_ISA_COMPILED
// No implicit FP contraction: GCC contracts a*b + c into FMA by default whenever the target has
// FMA, at places the scalar reference path does not fuse, which would break bit-identity with it.
// The kernels fuse explicitly (series::fmadd) where the scalar path does.
#pragma GCC optimize("fp-contract=off")
// Register-pressure-aware scheduling before register allocation: fewer spills in the long
// element and Voronoi blocks (16 ymm registers; a spilled 256-bit store costs AMD Zen 1 two
// cycles of its single store port). Scheduling changes no arithmetic.
#pragma GCC optimize("schedule-insns", "sched-pressure")

namespace softkoop::rod::kernels {
namespace {

struct Avx2 {
  typedef double T __attribute__((vector_size(32)));
  typedef __m256d M;
  static constexpr int W = 4;
  static T set1(double s) { return (T)_mm256_set1_pd(s); }
  static T load(const double* p) { return (T)_mm256_loadu_pd(p); }
  /// Unaligned, but an ordinary `double` store for alias analysis (GCC: a vector type aliases its
  /// element type). The intrinsic's may_alias store may alias anything, the view's fields
  /// included, which makes the compiler reload (and spill) the view's pointers in every block.
  typedef double U __attribute__((vector_size(32), aligned(8)));
  static void store(double* p, T a) { *reinterpret_cast<U*>(p) = a; }
  static T fma(T a, T b, T c) { return (T)_mm256_fmadd_pd((__m256d)a, (__m256d)b, (__m256d)c); }
  static T sqrt(T a) { return (T)_mm256_sqrt_pd((__m256d)a); }
  static M lt(T a, T b) { return _mm256_cmp_pd((__m256d)a, (__m256d)b, _CMP_LT_OQ); }
  static M mand(M a, M b) { return _mm256_and_pd(a, b); }
  static T blend(M m, T if_true, T if_false) {
    return (T)_mm256_blendv_pd((__m256d)if_false, (__m256d)if_true, m);
  }
  static unsigned bits(M m) { return static_cast<unsigned>(_mm256_movemask_pd(m)); }
  /// p[0], p[s], p[2s], p[3s]; lanes >= n (partial block) repeat lane 0.
  template <bool Full>
  static T gather(const double* p, int s, int n) {
    if (Full && s == 1) return load(p);
    auto at = [&](int i) { return p[(Full || i < n ? i : 0) * s]; };
    return (T)_mm256_set_pd(at(3), at(2), at(1), at(0));
  }
};

}  // namespace
}  // namespace softkoop::rod::kernels

namespace softkoop::rod::series {
namespace {
using Lanes = kernels::Avx2;
}  // namespace
}  // namespace softkoop::rod::series
#include "rod_lane_fmadd.hpp"
#include "rod_kernels_impl.hpp"

namespace softkoop::rod::kernels {
namespace {
constexpr KernelTable kAvx2Table = RodKernels<Avx2>::table("avx2");
}  // namespace
}  // namespace softkoop::rod::kernels

#endif  // SOFTKOOP_ISA_COMPILED
#include "common/isa_end.hpp"

namespace softkoop::rod::kernels {
#if SOFTKOOP_ISA_COMPILED
const KernelTable* avx2_table() { return &kAvx2Table; }
#else
const KernelTable* avx2_table() { return nullptr; }
#endif
}  // namespace softkoop::rod::kernels
