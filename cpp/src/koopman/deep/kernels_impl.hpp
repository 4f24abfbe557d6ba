#pragma once
// Implementation of the dense kernels (detail/deep_kernels.hpp), included by exactly three
// translation units: kernels_baseline.cpp, kernels_avx2.cpp and kernels_avx512.cpp. Everything
// is in an anonymous namespace so the builds never share a symbol (the vector units also rename
// Eigen's namespace, common/isa_begin.hpp).

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <type_traits>

#include "kernels_gemm.hpp"
#include "softkoop/detail/deep_kernels.hpp"

namespace softkoop::koopman::deep::kernels {
namespace {

template <class S>
using MatS = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
template <class S>
using CMap = Eigen::Map<const MatS<S>, 0, Eigen::OuterStride<>>;
template <class S>
using MMap = Eigen::Map<MatS<S>, 0, Eigen::OuterStride<>>;

template <class S>
void gemm_impl(bool ta, bool tb, Index m, Index n, Index k, const S* A, Index lda, const S* B,
               Index ldb, S* C, Index ldc, bool accumulate) {
  MMap<S> c(C, m, n, Eigen::OuterStride<>(ldc));
  if (k == 0) {
    if (!accumulate) c.setZero();
    return;
  }
  if (m == 0 || n == 0) return;
  // The three products of training (forward W x, backward Wᵀ g and g xᵀ) use the
  // register-blocked kernel (kernels_gemm.hpp); the unused op(A) op(B) = Aᵀ Bᵀ stays on Eigen.
  if (!tb) {
    gemm_detail::gemm_blocked<S, false>(ta, m, n, k, A, lda, B, ldb, C, ldc, accumulate);
    return;
  }
  if (!ta) {
    gemm_detail::gemm_blocked<S, true>(false, m, n, k, A, lda, B, ldb, C, ldc, accumulate);
    return;
  }
  CMap<S> a(A, k, m, Eigen::OuterStride<>(lda));
  CMap<S> b(B, n, k, Eigen::OuterStride<>(ldb));
  if (accumulate)
    c.noalias() += a.transpose() * b.transpose();
  else
    c.noalias() = a.transpose() * b.transpose();
}

// ---- fused layer kernels: the element-wise work runs in the GEMM's epilogue, on each
// register block of the output while it is in L1, instead of in separate passes over memory.

template <class S>
using Pk = gemm_detail::Packet<S>;

// e^x for a packet of doubles, |relative error| ≲ 1 ulp, for x in [−708, 709]; arguments
// outside are clamped to it (so e^x saturates at ~2.2e−308 and ~8.2e307 instead of reaching 0
// and inf — where it is used, ELU's e^x − 1 and tanh's 1 − 2 / (e^{2x} + 1), both round to
// the same results either way). Why not Eigen's pexp: for double it spends ~28 cycles per
// AVX-512 packet (its ldexp handles the full range in two steps), which made the ELU of the
// hidden layers cost as much as their GEMM. Here: x = n ln2 + r with |r| ≤ ln2 / 2 (Cody–Waite
// split of ln2), e^r by its Taylor polynomial of degree 13 (truncation < 5e−18), and 2^n
// built from n's bits by 64-bit integer ops (AVX2 / SSE2); AVX-512 below.
//
// MinusOne = true returns e^x − 1 instead (ELU): on the SSE2 / AVX2 paths as p·2^n − 1 in one
// FMA, instead of e^x then a subtraction (one rounding and one dependent step fewer).
template <class Pd, bool MinusOne = false>
inline Pd exp_double(const Pd& x_in) {
  namespace ei = Eigen::internal;
  [[maybe_unused]] const auto minus_one = [](const Pd& e) {
    return MinusOne ? ei::psub(e, ei::pset1<Pd>(1.0)) : e;
  };
#if defined(EIGEN_VECTORIZE_AVX512)
  // AVX-512: a finer reduction, x = (N / 16) ln2 + r with |r| ≤ ln2 / 32, e^x = 2^⌊N/16⌋ ·
  // 2^{(N mod 16)/16} · e^r, the 16 powers 2^{j/16} (correctly rounded) picked by one vpermi2pd
  // from two registers, e^r by its degree-7 Taylor polynomial (truncation < 2e−18): half the
  // polynomial of the generic path.
  const Pd x = ei::pmin(ei::pmax(x_in, ei::pset1<Pd>(-708.0)), ei::pset1<Pd>(709.0));
  const Pd shift = ei::pset1<Pd>(6755399441055744.0);  // 1.5·2^52: kd's low bits hold N
  const Pd kd = ei::pmadd(x, ei::pset1<Pd>(23.083120654223414), shift);  // 16 / ln2
  const Pd n = ei::psub(kd, shift);
  Pd r = ei::pmadd(n, ei::pset1<Pd>(-6.93147180369123816490e-01 / 16), x);
  r = ei::pmadd(n, ei::pset1<Pd>(-1.90821492927058770002e-10 / 16), r);
  const __m512d t_lo =
      _mm512_setr_pd(1.0, 1.0442737824274138, 1.0905077326652577, 1.1387886347566916,
                     1.189207115002721, 1.241857812073484, 1.2968395546510096, 1.3542555469368927);
  const __m512d t_hi =
      _mm512_setr_pd(1.4142135623730951, 1.4768261459394993, 1.5422108254079407, 1.6104903319492543,
                     1.681792830507429, 1.7562521603732995, 1.8340080864093424, 1.9152065613971474);
  // Index bits [3:0] of each 64-bit lane = N mod 16 (1.5·2^52 is a multiple of 16).
  const Pd t = _mm512_permutex2var_pd(t_lo, _mm512_castpd_si512(kd), t_hi);
  Pd p = ei::pset1<Pd>(1.0 / 5040.0);
  p = ei::pmadd(p, r, ei::pset1<Pd>(1.0 / 720.0));
  p = ei::pmadd(p, r, ei::pset1<Pd>(1.0 / 120.0));
  p = ei::pmadd(p, r, ei::pset1<Pd>(1.0 / 24.0));
  p = ei::pmadd(p, r, ei::pset1<Pd>(1.0 / 6.0));
  p = ei::pmadd(p, r, ei::pset1<Pd>(0.5));
  p = ei::pmadd(p, r, ei::pset1<Pd>(1.0));
  p = ei::pmadd(p, r, ei::pset1<Pd>(1.0));
  // vscalefpd multiplies by 2^⌊b⌋: b = N / 16 (exact).
  return minus_one(_mm512_scalef_pd(ei::pmul(t, p), ei::pmul(n, ei::pset1<Pd>(1.0 / 16))));
#elif defined(EIGEN_VECTORIZE_AVX) && !defined(EIGEN_VECTORIZE_AVX2)
  return minus_one(ei::pexp(x_in));  // AVX without AVX2 has no 256-bit integer ops
#elif defined(EIGEN_VECTORIZE_SSE2)
  const Pd x = ei::pmin(ei::pmax(x_in, ei::pset1<Pd>(-708.0)), ei::pset1<Pd>(709.0));
  // kd = x log2(e) + 1.5·2^52 rounds x log2(e) to the nearest integer n, held in the low
  // mantissa bits of kd; n = kd − 1.5·2^52 exactly.
  const Pd shift = ei::pset1<Pd>(6755399441055744.0);
  const Pd kd = ei::pmadd(x, ei::pset1<Pd>(1.4426950408889634074), shift);
  const Pd n = ei::psub(kd, shift);
  Pd r = ei::pmadd(n, ei::pset1<Pd>(-6.93147180369123816490e-01), x);  // ln2 high part
  r = ei::pmadd(n, ei::pset1<Pd>(-1.90821492927058770002e-10), r);     // ln2 low part
  // Σ_{k=0..13} r^k / k! by Estrin's scheme: pairs c_k + c_{k+1} r, combined with r², r⁴, r⁸.
  // Four dependent FMA levels instead of Horner's thirteen, for three more multiplies and the
  // same accuracy class: the ELU pass is bound by how many of these long chains the FP
  // scheduler holds at once, so the shorter chains make it faster.
  auto pair = [&](double a, double b) { return ei::pmadd(r, ei::pset1<Pd>(b), ei::pset1<Pd>(a)); };
  const Pd r2 = ei::pmul(r, r);
  const Pd r4 = ei::pmul(r2, r2);
  const Pd r8 = ei::pmul(r4, r4);
  const Pd p01 = pair(1.0, 1.0), p23 = pair(1.0 / 2.0, 1.0 / 6.0);
  const Pd p45 = pair(1.0 / 24.0, 1.0 / 120.0), p67 = pair(1.0 / 720.0, 1.0 / 5040.0);
  const Pd p89 = pair(1.0 / 40320.0, 1.0 / 362880.0);
  const Pd p1011 = pair(1.0 / 3628800.0, 1.0 / 39916800.0);
  const Pd p1213 = pair(1.0 / 479001600.0, 1.0 / 6227020800.0);
  const Pd q0 = ei::pmadd(p23, r2, p01), q1 = ei::pmadd(p67, r2, p45);
  const Pd q2 = ei::pmadd(p1011, r2, p89);
  const Pd w0 = ei::pmadd(q1, r4, q0), w1 = ei::pmadd(p1213, r4, q2);
  const Pd p = ei::pmadd(w1, r8, w0);
  // 2^n from n = kd's bits − 1.5·2^52's bits (an exact integer): biased exponent n + 1023,
  // normal as −1021 ≤ n ≤ 1023 after the clamp, so p·2^n is exact (p ∈ [0.7, 1.42]) and equals
  // the old exponent-field add bit for bit.
#if defined(EIGEN_VECTORIZE_AVX2)
  const Pd pow2n = _mm256_castsi256_pd(_mm256_slli_epi64(
      _mm256_add_epi64(_mm256_sub_epi64(_mm256_castpd_si256(kd), _mm256_castpd_si256(shift)),
                       _mm256_set1_epi64x(1023)),
      52));
#else
  const Pd pow2n = _mm_castsi128_pd(
      _mm_slli_epi64(_mm_add_epi64(_mm_sub_epi64(_mm_castpd_si128(kd), _mm_castpd_si128(shift)),
                                   _mm_set1_epi64x(1023)),
                     52));
#endif
  return MinusOne ? ei::pmadd(p, pow2n, ei::pset1<Pd>(-1.0)) : ei::pmul(p, pow2n);
#else
  return minus_one(ei::pexp(x_in));
#endif
}

template <class S, class Pk, bool MinusOne = false>
inline Pk exp_packet(const Pk& x) {
  if constexpr (std::is_same_v<S, double>) {
    return exp_double<Pk, MinusOne>(x);
  } else {
    const Pk e = Eigen::internal::pexp(x);  // Eigen's float exp is already short
    return MinusOne ? Eigen::internal::psub(e, Eigen::internal::pset1<Pk>(1.0f)) : e;
  }
}

// f(v) on a packet. Formulas use min/max/exp only (Eigen 3.4 vectorises neither select() nor
// double tanh and expm1): ELU(x) = max(x, 0) + (e^{min(x, 0)} − 1), x exactly for x > 0, its
// absolute error near 0 (half an ulp of 1) that of expm1; double tanh x = 1 − 2 / (e^{2x} + 1),
// absolute error ~1 ulp of 1, ±1 exactly at saturation; float tanh is Eigen's ptanh.
template <class S, Activation A>
inline Pk<S> activate(const Pk<S>& v) {
  namespace ei = Eigen::internal;
  const Pk<S> zero = ei::pset1<Pk<S>>(S(0)), one = ei::pset1<Pk<S>>(S(1));
  if constexpr (A == Activation::Identity) {
    return v;
  } else if constexpr (A == Activation::Relu) {
    return ei::pmax(v, zero);
  } else if constexpr (A == Activation::Elu) {
    return ei::padd(ei::pmax(v, zero), exp_packet<S, Pk<S>, true>(ei::pmin(v, zero)));
  } else if constexpr (std::is_same_v<S, float>) {
    return ei::ptanh(v);
  } else {
    const Pk<S> two = ei::pset1<Pk<S>>(S(2));
    return ei::psub(one, ei::pdiv(two, ei::padd(exp_packet<S>(ei::pmul(two, v)), one)));
  }
}

// g ⊙ f'(x) on a packet given a = f(x): tanh' = 1 − a², ELU' = 1 for a > 0 and eˣ = a + 1
// otherwise (= min(a, 0) + 1), ReLU' = [a > 0].
template <class S, Activation A>
inline Pk<S> times_derivative(const Pk<S>& g, const Pk<S>& a) {
  namespace ei = Eigen::internal;
  const Pk<S> zero = ei::pset1<Pk<S>>(S(0)), one = ei::pset1<Pk<S>>(S(1));
  if constexpr (A == Activation::Identity) {
    return g;
  } else if constexpr (A == Activation::Tanh) {
    return ei::pmul(g, ei::psub(one, ei::pmul(a, a)));
  } else if constexpr (A == Activation::Elu) {
    return ei::pmul(g, ei::padd(ei::pmin(a, zero), one));
  } else {
    return ei::pand(ei::pcmp_lt(zero, a), g);
  }
}

// Second operands of gemm_detail::apply_block.
template <class S>
struct BiasColumn {  // b broadcast along the columns, rows from row0
  const S* b;
  Pk<S> packet(Index r, Index) const { return Eigen::internal::ploadu<Pk<S>>(b + r); }
  Pk<S> partial(Index r, Index, Index count) const {
    return gemm_detail::load_partial(b + r, count);
  }
};
template <class S>
struct MatrixBlock {  // the block of a column-major matrix at the same position as C's
  const S* a;
  Index ld;
  Pk<S> packet(Index r, Index j) const { return Eigen::internal::ploadu<Pk<S>>(a + r + j * ld); }
  Pk<S> partial(Index r, Index j, Index count) const {
    return gemm_detail::load_partial(a + r + j * ld, count);
  }
};

template <class S, Activation A>
struct BiasActivate {
  const S* bias;
  void operator()(S* c, Index ldc, Index row0, Index rows, Index, Index cols) const {
    gemm_detail::apply_block(
        c, ldc, rows, cols,
        [](const Pk<S>& v, const Pk<S>& b) { return activate<S, A>(Eigen::internal::padd(v, b)); },
        BiasColumn<S>{bias + row0});
  }
};

template <class S, Activation A>
struct TimesDerivative {
  const S* a;
  Index lda;
  void operator()(S* c, Index ldc, Index row0, Index rows, Index col0, Index cols) const {
    gemm_detail::apply_block(
        c, ldc, rows, cols,
        [](const Pk<S>& g, const Pk<S>& x) { return times_derivative<S, A>(g, x); },
        MatrixBlock<S>{a + row0 + col0 * lda, lda});
  }
};

// The element-wise kernels run the same packet code as the fused epilogues (on the whole
// matrix as one block), so fused and unfused passes give bitwise equal results and neither
// depends on where a buffer happens to be aligned.
// Calls run(epilogue) with the bias + activation epilogue of `act` (one instantiation each).
template <class S, class Run>
void with_bias_activate(Activation act, const S* bias, Run&& run) {
  switch (act) {
    case Activation::Identity: return run(BiasActivate<S, Activation::Identity>{bias});
    case Activation::Tanh: return run(BiasActivate<S, Activation::Tanh>{bias});
    case Activation::Elu: return run(BiasActivate<S, Activation::Elu>{bias});
    case Activation::Relu: return run(BiasActivate<S, Activation::Relu>{bias});
  }
}

template <class S>
void bias_activate_impl(Activation act, S* a, Index rows, Index cols, const S* bias) {
  with_bias_activate(act, bias, [&](auto epi) { epi(a, rows, 0, rows, 0, cols); });
}

template <class S>
void activation_backward_impl(Activation act, S* g, const S* a, Index size) {
  auto run = [&](auto epi) { epi(g, size, 0, size, 0, 1); };
  switch (act) {
    case Activation::Identity: return;
    case Activation::Tanh: return run(TimesDerivative<S, Activation::Tanh>{a, size});
    case Activation::Elu: return run(TimesDerivative<S, Activation::Elu>{a, size});
    case Activation::Relu: return run(TimesDerivative<S, Activation::Relu>{a, size});
  }
}

template <class S>
void dense_forward_impl(Activation act, Index m, Index n, Index k, const S* W, Index ldw,
                        const S* X, Index ldx, const S* bias, S* out, Index ldo) {
  with_bias_activate(act, bias, [&](auto epi) {
    gemm_detail::gemm_blocked<S, false>(false, m, n, k, W, ldw, X, ldx, out, ldo, false, epi);
  });
}

template <class S>
void dense_input_grad_impl(Activation act, Index m, Index n, Index k, const S* W, Index ldw,
                           const S* G, Index ldg, const S* a, Index lda, S* out, Index ldo) {
  auto run = [&](auto epi) {
    gemm_detail::gemm_blocked<S, false>(true, m, n, k, W, ldw, G, ldg, out, ldo, false, epi);
  };
  switch (act) {
    case Activation::Identity: return run(gemm_detail::NoEpilogue{});
    case Activation::Tanh: return run(TimesDerivative<S, Activation::Tanh>{a, lda});
    case Activation::Elu: return run(TimesDerivative<S, Activation::Elu>{a, lda});
    case Activation::Relu: return run(TimesDerivative<S, Activation::Relu>{a, lda});
  }
}

// One fused pass of the Adam update (adam.hpp) over θ, g, m, v: for the grid network's ~16M
// parameters three separate vector passes would read and write the arrays more often, and the portable
// build divides and takes square roots two doubles at a time. Same operations in the same
// order as the Eigen expressions of AdamState::update (so the same results to round-off):
//   m += (1−β1)(g − m);  v = v β2 + (1−β2) g²;  θ −= (step m) / (√v / bc2 + ε).
template <class S>
bool adam_update_impl(S* theta, const S* g, S* m, S* v, Index n, S beta1, S beta2, S step_size,
                      S bc2_sqrt, S eps) {
  namespace ei = Eigen::internal;
  constexpr Index P = gemm_detail::kPacket<S>;
  const S c1 = S(1) - beta1, c2 = S(1) - beta2;
  const Pk<S> pc1 = ei::pset1<Pk<S>>(c1), pc2 = ei::pset1<Pk<S>>(c2);
  const Pk<S> pb2 = ei::pset1<Pk<S>>(beta2), pstep = ei::pset1<Pk<S>>(step_size);
  const Pk<S> pbc2 = ei::pset1<Pk<S>>(bc2_sqrt), peps = ei::pset1<Pk<S>>(eps);
  // Finiteness: Σ 0·g stays 0 unless some g is ±inf or NaN (0·inf = NaN), one FMA per packet.
  const Pk<S> pzero = ei::pset1<Pk<S>>(S(0));
  Pk<S> nonfinite = pzero;
  S nonfinite_tail = S(0);
  Index i = 0;
  for (; i + P <= n; i += P) {
    const Pk<S> gi = ei::ploadu<Pk<S>>(g + i);
    nonfinite = ei::pmadd(gi, pzero, nonfinite);
    Pk<S> mi = ei::ploadu<Pk<S>>(m + i), vi = ei::ploadu<Pk<S>>(v + i);
    mi = ei::padd(mi, ei::pmul(pc1, ei::psub(gi, mi)));
    vi = ei::padd(ei::pmul(vi, pb2), ei::pmul(pc2, ei::pmul(gi, gi)));
    const Pk<S> denom = ei::padd(ei::pdiv(ei::psqrt(vi), pbc2), peps);
    ei::pstoreu(theta + i,
                ei::psub(ei::ploadu<Pk<S>>(theta + i), ei::pdiv(ei::pmul(pstep, mi), denom)));
    ei::pstoreu(m + i, mi);
    ei::pstoreu(v + i, vi);
  }
  for (; i < n; ++i) {
    nonfinite_tail += S(0) * g[i];
    m[i] = m[i] + c1 * (g[i] - m[i]);
    v[i] = v[i] * beta2 + c2 * (g[i] * g[i]);
    theta[i] = theta[i] - (step_size * m[i]) / (std::sqrt(v[i]) / bc2_sqrt + eps);
  }
  return ei::predux(nonfinite) + nonfinite_tail == S(0);
}

// out += Σ_j G(:, j) (the bias gradient of a dense layer): blocks of four packets of rows
// accumulate down the columns in registers, so G is read once, contiguously within a column.
template <class S>
void add_row_sums_impl(const S* G, Index rows, Index cols, Index ldg, S* out) {
  namespace ei = Eigen::internal;
  constexpr Index P = gemm_detail::kPacket<S>;
  constexpr Index kBlock = 4;
  Index i = 0;
  for (; i + kBlock * P <= rows; i += kBlock * P) {
    Pk<S> acc[kBlock];
    for (Index b = 0; b < kBlock; ++b) acc[b] = ei::pset1<Pk<S>>(S(0));
    for (Index j = 0; j < cols; ++j)
      for (Index b = 0; b < kBlock; ++b)
        acc[b] = ei::padd(acc[b], ei::ploadu<Pk<S>>(G + i + b * P + j * ldg));
    for (Index b = 0; b < kBlock; ++b)
      ei::pstoreu(out + i + b * P, ei::padd(ei::ploadu<Pk<S>>(out + i + b * P), acc[b]));
  }
  for (; i < rows; i += P) {
    const Index count = std::min(P, rows - i);
    Pk<S> acc = ei::pset1<Pk<S>>(S(0));
    if (count == P) {
      for (Index j = 0; j < cols; ++j) acc = ei::padd(acc, ei::ploadu<Pk<S>>(G + i + j * ldg));
      ei::pstoreu(out + i, ei::padd(ei::ploadu<Pk<S>>(out + i), acc));
    } else {
      for (Index j = 0; j < cols; ++j)
        acc = ei::padd(acc, gemm_detail::load_partial(G + i + j * ldg, count));
      gemm_detail::store_partial(out + i, ei::padd(gemm_detail::load_partial(out + i, count), acc),
                                 count);
    }
  }
}

template <class S>
Table<S> make_table(const char* isa) {
  return Table<S>{&gemm_impl<S>,
                  &bias_activate_impl<S>,
                  &activation_backward_impl<S>,
                  &dense_forward_impl<S>,
                  &dense_input_grad_impl<S>,
                  &adam_update_impl<S>,
                  &add_row_sums_impl<S>,
                  isa,
                  gemm_detail::kPacket<S>};
}

}  // namespace
}  // namespace softkoop::koopman::deep::kernels
