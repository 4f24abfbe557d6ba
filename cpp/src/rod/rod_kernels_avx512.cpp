// AVX-512F build of the rod kernels (rod_kernels_impl.hpp), 8 elements per instruction. Selected at
// run time by rod_isa.cpp only when the CPU supports AVX-512F. `#pragma GCC target` enables the
// instructions for the kernel templates of this unit only; they have internal linkage and the
// unit instantiates no Eigen or standard-library templates, so nothing compiled for AVX-512 can be
// merged by the linker into the portable code. No FMA: results stay bit-identical to the
// scalar reference path.
#include <cmath>
#include <immintrin.h>

#include "rod_kernel_view.hpp"

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#pragma GCC push_options
#pragma GCC target("avx512f")
// No FP contraction: GCC contracts a*b + c into FMA by default whenever the target has FMA
// (AVX-512F implies it), which would break bit-identity with the scalar reference path.
#pragma GCC optimize("fp-contract=off")
// No memcpy/memset idioms: copies of register blocks must stay vector moves (see tr_load_full).
#pragma GCC optimize("no-tree-loop-distribute-patterns")

namespace softkoop::rod::kernels {
namespace {

struct Avx512 {
  typedef double T __attribute__((vector_size(64)));
  typedef __mmask8 M;
  static constexpr int W = 8;
  static T set1(double s) { return (T)_mm512_set1_pd(s); }
  static T load(const double* p) { return (T)_mm512_loadu_pd(p); }
  static void store(double* p, T a) { _mm512_storeu_pd(p, (__m512d)a); }
  static T sqrt(T a) { return (T)_mm512_maskz_sqrt_pd(0xFF, (__m512d)a); }  // maskz: avoids a GCC 12 -Wuninitialized false positive in _mm512_sqrt_pd
  static M lt(T a, T b) { return _mm512_cmp_pd_mask((__m512d)a, (__m512d)b, _CMP_LT_OQ); }
  static M mand(M a, M b) { return static_cast<M>(a & b); }
  static T blend(M m, T if_true, T if_false) { return (T)_mm512_mask_blend_pd(m, (__m512d)if_false, (__m512d)if_true); }
  static unsigned bits(M m) { return static_cast<unsigned>(m); }
  /// p[0], p[s], ..., p[7s]; lanes >= n (partial block) repeat lane 0.
  template <bool Full>
  static T gather(const double* p, int s, int n) {
    if (Full && s == 1) return load(p);
    auto at = [&](int i) { return p[(Full || i < n ? i : 0) * s]; };
    return (T)_mm512_set_pd(at(7), at(6), at(5), at(4), at(3), at(2), at(1), at(0));
  }

  // Interleaved arrays <-> lanes: item e (of 8 consecutive ones) has component j at p[S·e + j],
  // S = 3 (vectors) or 9 (director blocks). A full block is S contiguous 8-double loads; lane e
  // of component J is in register (S·e + J)/8 at lane (S·e + J)%8, distinct lanes for e = 0..7
  // because S is odd: masked moves collect them (one per register touched) and one permute
  // orders them; stores do the inverse. (Hardware gathers/scatters were slower.)
  template <int... K>
  struct Ints {};
  static constexpr unsigned lanes_of(int S, int J, int m) {  // lanes of register m holding component J
    unsigned k = 0;
    for (int e = 0; e < 8; ++e)
      if ((S * e + J) / 8 == m) k |= 1u << ((S * e + J) % 8);
    return k;
  }
  template <int S, int J, int M>
  static void take(__m512d& b, const __m512d* L) {
    constexpr unsigned k = lanes_of(S, J, M);
    if constexpr (k != 0) b = _mm512_mask_mov_pd(b, static_cast<__mmask8>(k), L[M]);
  }
  template <int S, int J, int... M>
  static T tr_in_one(const __m512d* L) {
    __m512d b = _mm512_setzero_pd();
    (take<S, J, M>(b, L), ...);
    const __m512i idx = _mm512_set_epi64((7 * S + J) % 8, (6 * S + J) % 8, (5 * S + J) % 8, (4 * S + J) % 8,
                                         (3 * S + J) % 8, (2 * S + J) % 8, (S + J) % 8, J % 8);
    return (T)_mm512_maskz_permutexvar_pd(0xFF, idx, b);
  }
  template <int S, int... J>
  static void tr_load_full(const double* p, T* out, Ints<J...>) {
    const __m512d L[S] = {_mm512_loadu_pd(p + 8 * J)...};
    ((out[J] = tr_in_one<S, J, J...>(L)), ...);
  }
  static constexpr long long inv_lane(int S, int J, int l) {  // item e with (S·e + J)%8 == l
    for (int e = 0; e < 8; ++e)
      if ((S * e + J) % 8 == l) return e;
    return 0;
  }
  template <int S, int J>
  static __m512d tr_out_perm(T v) {
    const __m512i idx = _mm512_set_epi64(inv_lane(S, J, 7), inv_lane(S, J, 6), inv_lane(S, J, 5), inv_lane(S, J, 4),
                                         inv_lane(S, J, 3), inv_lane(S, J, 2), inv_lane(S, J, 1), inv_lane(S, J, 0));
    return _mm512_maskz_permutexvar_pd(0xFF, idx, (__m512d)v);
  }
  template <int S, int M, int J>
  static void put(__m512d& o, const __m512d* B) {
    constexpr unsigned k = lanes_of(S, J, M);
    if constexpr (k != 0) o = _mm512_mask_mov_pd(o, static_cast<__mmask8>(k), B[J]);
  }
  template <int S, int M, int... J>
  static void tr_store_one(double* p, const __m512d* B) {
    __m512d o = _mm512_setzero_pd();
    (put<S, M, J>(o, B), ...);
    _mm512_storeu_pd(p + 8 * M, o);
  }
  template <int S, int... J>
  static void tr_store_full(double* p, const T* in, Ints<J...>) {
    const __m512d B[S] = {tr_out_perm<S, J>(in[J])...};
    (tr_store_one<S, J, J...>(p, B), ...);
  }
  template <int S, bool Full>
  static void load_tr(const double* p, int n, T* out) {
    if constexpr (Full) {
      if constexpr (S == 3)
        tr_load_full<3>(p, out, Ints<0, 1, 2>{});
      else
        tr_load_full<9>(p, out, Ints<0, 1, 2, 3, 4, 5, 6, 7, 8>{});
    } else {
      for (int j = 0; j < S; ++j) out[j] = gather<false>(p + j, S, n);
    }
  }
  template <int S, bool Full>
  static void store_tr(double* p, int n, const T* in) {
    if constexpr (Full) {
      if constexpr (S == 3)
        tr_store_full<3>(p, in, Ints<0, 1, 2>{});
      else
        tr_store_full<9>(p, in, Ints<0, 1, 2, 3, 4, 5, 6, 7, 8>{});
    } else {
      for (int j = 0; j < S; ++j)
        for (int i = 0; i < n; ++i) p[i * S + j] = in[j][i];
    }
  }
  // (maskz_ forms with a full mask throughout: the plain intrinsics trip a GCC 12
  // -Wuninitialized false positive on their _mm512_undefined_pd() pass-through operand.)
  /// out[m] lane l = a[(8m + l)/3], m = 0..2 (a per-item factor for 24 interleaved values).
  static void expand3(const double* a, T* out) {
    const __m512d v = _mm512_loadu_pd(a);
    out[0] = (T)_mm512_maskz_permutexvar_pd(0xFF, _mm512_set_epi64(2, 2, 1, 1, 1, 0, 0, 0), v);
    out[1] = (T)_mm512_maskz_permutexvar_pd(0xFF, _mm512_set_epi64(5, 4, 4, 4, 3, 3, 3, 2), v);
    out[2] = (T)_mm512_maskz_permutexvar_pd(0xFF, _mm512_set_epi64(7, 7, 7, 6, 6, 6, 5, 5), v);
  }
  template <bool Full> static void load3(const double* p, int n, T* out) { load_tr<3, Full>(p, n, out); }
  template <bool Full> static void load9(const double* p, int n, T* out) { load_tr<9, Full>(p, n, out); }
  template <bool Full> static void store3(double* p, int n, const T* in) { store_tr<3, Full>(p, n, in); }
  template <bool Full> static void store9(double* p, int n, const T* in) { store_tr<9, Full>(p, n, in); }
};

}  // namespace
}  // namespace softkoop::rod::kernels

#include "rod_kernels_impl.hpp"

namespace softkoop::rod::kernels {
namespace {
constexpr KernelTable kAvx512Table = RodKernels<Avx512>::table("avx512");
}  // namespace
}  // namespace softkoop::rod::kernels

#pragma GCC pop_options

namespace softkoop::rod::kernels {
const KernelTable* avx512_table() { return &kAvx512Table; }
}  // namespace softkoop::rod::kernels

#else
namespace softkoop::rod::kernels {
const KernelTable* avx512_table() { return nullptr; }
}  // namespace softkoop::rod::kernels
#endif
