// AVX-512F build of the rod kernels (rod_kernels_impl.hpp), 8 elements per instruction. Selected at
// run time (rod_isa.cpp, table_for) only when the active ISA is AVX-512. The ISA region
// (common/isa_begin.hpp) enables the instructions for the kernel templates of this unit only;
// they have internal linkage and the unit instantiates no Eigen or standard-library templates.
// Fused multiply-adds exactly where the scalar reference path has them (series::fmadd), none
// contracted implicitly: results stay bit-identical to the scalar path.
#include <cmath>
#include <immintrin.h>

#include "rod_kernel_table.hpp"

#define SOFTKOOP_ISA_UNIT 2
#include "common/isa_begin.hpp"
#if SOFTKOOP_ISA_COMPILED
// No implicit FP contraction: GCC contracts a*b + c into FMA by default whenever the target has
// FMA, at places the scalar reference path does not fuse, which would break bit-identity with it.
// The kernels fuse explicitly (series::fmadd) where the scalar path does.
#pragma GCC optimize("fp-contract=off")

namespace softkoop::rod::kernels {
namespace {

struct Avx512 {
  typedef double T __attribute__((vector_size(64)));
  typedef __mmask8 M;
  static constexpr int W = 8;
  static T set1(double s) { return (T)_mm512_set1_pd(s); }
  static T load(const double* p) { return (T)_mm512_loadu_pd(p); }
  /// An ordinary `double` store for alias analysis (see rod_kernels_avx2.cpp Avx2::store).
  typedef double U __attribute__((vector_size(64), aligned(8)));
  static void store(double* p, T a) { *reinterpret_cast<U*>(p) = a; }
  static T fma(T a, T b, T c) { return (T)_mm512_fmadd_pd((__m512d)a, (__m512d)b, (__m512d)c); }
  static T sqrt(T a) {
    return (T)_mm512_maskz_sqrt_pd(0xFF, (__m512d)a);
  }  // maskz: avoids a GCC 12 -Wuninitialized false positive in _mm512_sqrt_pd
  static M lt(T a, T b) { return _mm512_cmp_pd_mask((__m512d)a, (__m512d)b, _CMP_LT_OQ); }
  static M mand(M a, M b) { return static_cast<M>(a & b); }
  static T blend(M m, T if_true, T if_false) {
    return (T)_mm512_mask_blend_pd(m, (__m512d)if_false, (__m512d)if_true);
  }
  static unsigned bits(M m) { return static_cast<unsigned>(m); }
  /// p[0], p[s], ..., p[7s]; lanes >= n (partial block) repeat lane 0.
  template <bool Full>
  static T gather(const double* p, int s, int n) {
    if (Full && s == 1) return load(p);
    auto at = [&](int i) { return p[(Full || i < n ? i : 0) * s]; };
    return (T)_mm512_set_pd(at(7), at(6), at(5), at(4), at(3), at(2), at(1), at(0));
  }
};

}  // namespace
}  // namespace softkoop::rod::kernels

namespace softkoop::rod::series {
namespace {
using Lanes = kernels::Avx512;
}  // namespace
}  // namespace softkoop::rod::series
#include "rod_lane_fmadd.hpp"
#include "rod_kernels_impl.hpp"

namespace softkoop::rod::kernels {
namespace {
constexpr KernelTable kAvx512Table = RodKernels<Avx512>::table("avx512");
}  // namespace
}  // namespace softkoop::rod::kernels

#endif  // SOFTKOOP_ISA_COMPILED
#include "common/isa_end.hpp"

namespace softkoop::rod::kernels {
#if SOFTKOOP_ISA_COMPILED
const KernelTable* avx512_table() { return &kAvx512Table; }
#else
const KernelTable* avx512_table() { return nullptr; }
#endif
}  // namespace softkoop::rod::kernels
