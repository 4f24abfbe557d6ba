#pragma once
// Implementation of the dense kernels (kernels.hpp), included by exactly three translation
// units: kernels_generic.cpp, kernels_avx2.cpp and kernels_avx512.cpp. Everything is in an
// anonymous namespace so the builds never share a symbol (the vector units also rename
// Eigen's namespace, see kernels_avx2.cpp).

#include <Eigen/Core>
#include <type_traits>

#include "kernels_gemm.hpp"
#include "softkoop/koopman/deep/kernels.hpp"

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
  if (accumulate) c.noalias() += a.transpose() * b.transpose();
  else c.noalias() = a.transpose() * b.transpose();
}

template <class S>
void bias_activate_impl(Activation act, S* a, Index rows, Index cols, const S* bias) {
  Eigen::Map<MatS<S>> x(a, rows, cols);
  x.colwise() += Eigen::Map<const Eigen::Matrix<S, Eigen::Dynamic, 1>>(bias, rows);
  if (act == Activation::Identity) return;
  if (act == Activation::Relu) {
    x = x.cwiseMax(S(0));
    return;
  }
  // tanh and ELU run on a buffer allocated by this unit (aligned to its packet size): Eigen
  // splits a loop into a scalar head up to the first aligned address and packets after it, and
  // scalar and packet exp round differently, so working in place would make results depend on
  // where the caller's buffer happens to be allocated. With the buffer they depend on the data
  // only (bitwise reproducible training and resume).
  using Arr = Eigen::Array<S, Eigen::Dynamic, 1>;
  static thread_local Arr buf;
  const Index size = rows * cols;
  if (buf.size() < size) buf.resize(size);
  auto v = buf.head(size);
  v = Eigen::Map<const Arr>(a, size);
  // Formulas use min/max/exp only: Eigen 3.4 vectorises neither select() nor double tanh and
  // expm1, and these are the element-wise hot spots of training.
  if (act == Activation::Tanh) {
    if constexpr (std::is_same_v<S, float>) {
      v = v.tanh();
    } else {
      // tanh x = 1 − 2 / (e^{2x} + 1): absolute error ~1 ulp of 1; ±1 exactly at overflow.
      v = S(1) - S(2) / ((S(2) * v).exp() + S(1));
    }
  } else {
    // ELU(x) = max(x, 0) + (e^{min(x, 0)} − 1): x for x > 0 (exactly), eˣ − 1 otherwise;
    // its absolute error near 0 (half an ulp of 1) is that of expm1.
    v = v.max(S(0)) + (v.min(S(0)).exp() - S(1));
  }
  Eigen::Map<Arr>(a, size) = v;
}

template <class S>
void activation_backward_impl(Activation act, S* g, const S* a, Index size) {
  Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>> gv(g, size);
  Eigen::Map<const Eigen::Array<S, Eigen::Dynamic, 1>> av(a, size);
  switch (act) {
    case Activation::Identity: return;
    case Activation::Tanh: gv *= S(1) - av.square(); return;
    case Activation::Elu: gv *= av.min(S(0)) + S(1); return;  // 1 for a > 0, eˣ = a + 1 else
    case Activation::Relu: gv = (av > S(0)).select(gv, S(0)); return;
  }
}

// ---- fused layer kernels: the element-wise work runs in the GEMM's epilogue, on each
// register block of the output while it is in L1, instead of in separate passes over memory.

template <class S>
using Pk = gemm_detail::Packet<S>;

// f(v) on a packet: the formulas of bias_activate_impl, written with the packet primitives
// (the same operations in the same order).
template <class S, Activation A>
inline Pk<S> activate(const Pk<S>& v) {
  namespace ei = Eigen::internal;
  const Pk<S> zero = ei::pset1<Pk<S>>(S(0)), one = ei::pset1<Pk<S>>(S(1));
  if constexpr (A == Activation::Identity) {
    return v;
  } else if constexpr (A == Activation::Relu) {
    return ei::pmax(v, zero);
  } else if constexpr (A == Activation::Elu) {
    return ei::padd(ei::pmax(v, zero), ei::psub(ei::pexp(ei::pmin(v, zero)), one));
  } else if constexpr (std::is_same_v<S, float>) {
    return ei::ptanh(v);
  } else {
    const Pk<S> two = ei::pset1<Pk<S>>(S(2));
    return ei::psub(one, ei::pdiv(two, ei::padd(ei::pexp(ei::pmul(two, v)), one)));
  }
}

// g ⊙ f'(x) on a packet given a = f(x): the formulas of activation_backward_impl.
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
  S scalar(Index r, Index) const { return b[r]; }
};
template <class S>
struct MatrixBlock {  // the block of a column-major matrix at the same position as C's
  const S* a;
  Index ld;
  Pk<S> packet(Index r, Index j) const { return Eigen::internal::ploadu<Pk<S>>(a + r + j * ld); }
  S scalar(Index r, Index j) const { return a[r + j * ld]; }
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

template <class S>
void dense_forward_impl(Activation act, Index m, Index n, Index k, const S* W, Index ldw,
                        const S* X, Index ldx, const S* bias, S* out, Index ldo) {
  auto run = [&](auto epi) {
    gemm_detail::gemm_blocked<S, false>(false, m, n, k, W, ldw, X, ldx, out, ldo, false, epi);
  };
  switch (act) {
    case Activation::Identity: return run(BiasActivate<S, Activation::Identity>{bias});
    case Activation::Tanh: return run(BiasActivate<S, Activation::Tanh>{bias});
    case Activation::Elu: return run(BiasActivate<S, Activation::Elu>{bias});
    case Activation::Relu: return run(BiasActivate<S, Activation::Relu>{bias});
  }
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

template <class S>
Table<S> make_table(const char* isa) {
  return Table<S>{&gemm_impl<S>,          &bias_activate_impl<S>, &activation_backward_impl<S>,
                  &dense_forward_impl<S>, &dense_input_grad_impl<S>, isa};
}

}  // namespace
}  // namespace softkoop::koopman::deep::kernels
