// AVX2 build of the rod kernels (rod_kernels_impl.hpp), 4 elements per instruction. Selected at
// run time by rod_isa.cpp only when the CPU supports AVX2. `#pragma GCC target` enables the
// instructions for the kernel templates of this unit only; they have internal linkage and the
// unit instantiates no Eigen or standard-library templates, so nothing compiled for AVX2 can be
// merged by the linker into the portable code. No FMA: results stay bit-identical to the
// scalar reference path.
#include <cmath>
#include <immintrin.h>

#include "rod_kernel_view.hpp"

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#pragma GCC push_options
#pragma GCC target("avx2")
// No FP contraction: GCC contracts a*b + c into FMA by default whenever the target has FMA
// (AVX-512F implies it), which would break bit-identity with the scalar reference path.
#pragma GCC optimize("fp-contract=off")
// No memcpy/memset idioms: copies of register blocks must stay vector moves (see tr_load_full).
#pragma GCC optimize("no-tree-loop-distribute-patterns")

namespace softkoop::rod::kernels {
namespace {

struct Avx2 {
  typedef double T __attribute__((vector_size(32)));
  typedef __m256d M;
  static constexpr int W = 4;
  static T set1(double s) { return (T)_mm256_set1_pd(s); }
  static T load(const double* p) { return (T)_mm256_loadu_pd(p); }
  static void store(double* p, T a) { _mm256_storeu_pd(p, (__m256d)a); }
  static T sqrt(T a) { return (T)_mm256_sqrt_pd((__m256d)a); }
  static M lt(T a, T b) { return _mm256_cmp_pd((__m256d)a, (__m256d)b, _CMP_LT_OQ); }
  static M mand(M a, M b) { return _mm256_and_pd(a, b); }
  static T blend(M m, T if_true, T if_false) { return (T)_mm256_blendv_pd((__m256d)if_false, (__m256d)if_true, m); }
  static unsigned bits(M m) { return static_cast<unsigned>(_mm256_movemask_pd(m)); }
  /// p[0], p[s], p[2s], p[3s]; lanes >= n (partial block) repeat lane 0.
  template <bool Full>
  static T gather(const double* p, int s, int n) {
    if (Full && s == 1) return load(p);
    auto at = [&](int i) { return p[(Full || i < n ? i : 0) * s]; };
    return (T)_mm256_set_pd(at(3), at(2), at(1), at(0));
  }

  // Interleaved arrays <-> lanes: item e (of 4 consecutive ones) has component j at p[S·e + j],
  // S = 3 (vectors) or 9 (director blocks). A full block is S contiguous 4-double loads; lane e
  // of component j is in load (S·e + j)/4 at lane (S·e + j)%4, and because S is odd those lanes
  // are distinct for e = 0..3: three blends collect them in one register and one cross-lane
  // permute orders them. (Inserting scalar loads lane by lane costs three shuffles per
  // component, all on the one shuffle port, which made these kernels shuffle-bound.)
  template <int S, int J>
  static T tr_in(const __m256d* L) {
    constexpr int s0 = J, s1 = S + J, s2 = 2 * S + J, s3 = 3 * S + J;
    __m256d b = L[s0 >> 2];
    b = _mm256_blend_pd(b, L[s1 >> 2], 1 << (s1 & 3));
    b = _mm256_blend_pd(b, L[s2 >> 2], 1 << (s2 & 3));
    b = _mm256_blend_pd(b, L[s3 >> 2], 1 << (s3 & 3));
    return (T)_mm256_permute4x64_pd(b, (s0 & 3) | ((s1 & 3) << 2) | ((s2 & 3) << 4) | ((s3 & 3) << 6));
  }
  // The S loads are written out (not a loop over an array): GCC turned that loop into a
  // `rep movsq` copy to the stack, whose 8-byte stores then stalled the 32-byte reloads.
  template <int S, int... J>
  static void tr_load_full(const double* p, T* out) {
    const __m256d L[S] = {_mm256_loadu_pd(p + 4 * J)...};
    ((out[J] = tr_in<S, J>(L)), ...);
  }
  // Inverse: lane e of component J goes to lane (S·e + J)%4, then each output load M blends
  // the four components its lanes hold.
  template <int S, int J>
  static __m256d tr_out_perm(T v) {
    constexpr int imm = (0 << (2 * (J & 3))) | (1 << (2 * ((S + J) & 3))) | (2 << (2 * ((2 * S + J) & 3))) |
                        (3 << (2 * ((3 * S + J) & 3)));
    return _mm256_permute4x64_pd((__m256d)v, imm);
  }
  template <int S, int M>
  static void tr_out_store(double* p, const __m256d* B) {
    __m256d o = B[(4 * M) % S];
    o = _mm256_blend_pd(o, B[(4 * M + 1) % S], 2);
    o = _mm256_blend_pd(o, B[(4 * M + 2) % S], 4);
    o = _mm256_blend_pd(o, B[(4 * M + 3) % S], 8);
    _mm256_storeu_pd(p + 4 * M, o);
  }
  template <int S, int... K>
  static void tr_out_all(double* p, const T* in) {
    __m256d B[S];
    ((B[K] = tr_out_perm<S, K>(in[K])), ...);
    (tr_out_store<S, K>(p, B), ...);
  }
  template <int S, bool Full>
  static void load_tr(const double* p, int n, T* out) {
    if constexpr (Full) {
      if constexpr (S == 3)
        tr_load_full<3, 0, 1, 2>(p, out);
      else
        tr_load_full<9, 0, 1, 2, 3, 4, 5, 6, 7, 8>(p, out);
    } else {
      for (int j = 0; j < S; ++j) out[j] = gather<false>(p + j, S, n);
    }
  }
  template <int S, bool Full>
  static void store_tr(double* p, int n, const T* in) {
    if constexpr (Full) {
      if constexpr (S == 3)
        tr_out_all<3, 0, 1, 2>(p, in);
      else
        tr_out_all<9, 0, 1, 2, 3, 4, 5, 6, 7, 8>(p, in);
    } else {
      for (int j = 0; j < S; ++j)
        for (int i = 0; i < n; ++i) p[i * S + j] = in[j][i];
    }
  }
  /// out[m] lane l = a[(4m + l)/3], m = 0..2 (a per-item factor for 12 interleaved values).
  static void expand3(const double* a, T* out) {
    const __m256d v = _mm256_loadu_pd(a);
    out[0] = (T)_mm256_permute4x64_pd(v, 0x40);  // a0 a0 a0 a1
    out[1] = (T)_mm256_permute4x64_pd(v, 0xA5);  // a1 a1 a2 a2
    out[2] = (T)_mm256_permute4x64_pd(v, 0xFE);  // a2 a3 a3 a3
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
constexpr KernelTable kAvx2Table = RodKernels<Avx2>::table("avx2");
}  // namespace
}  // namespace softkoop::rod::kernels

#pragma GCC pop_options

namespace softkoop::rod::kernels {
const KernelTable* avx2_table() { return &kAvx2Table; }
}  // namespace softkoop::rod::kernels

#else
namespace softkoop::rod::kernels {
const KernelTable* avx2_table() { return nullptr; }
}  // namespace softkoop::rod::kernels
#endif
