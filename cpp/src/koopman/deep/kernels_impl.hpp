#pragma once
// Implementation of the dense kernels (kernels.hpp), included by exactly two translation units:
// kernels_generic.cpp and kernels_avx2.cpp. Everything is in an anonymous namespace so the two
// builds never share a symbol (the AVX2 unit also renames Eigen's namespace, see there).

#include <Eigen/Core>
#include <type_traits>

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
  CMap<S> a(A, ta ? k : m, ta ? m : k, Eigen::OuterStride<>(lda));
  CMap<S> b(B, tb ? n : k, tb ? k : n, Eigen::OuterStride<>(ldb));
  if (!ta && !tb) {
    if (accumulate) c.noalias() += a * b; else c.noalias() = a * b;
  } else if (ta && !tb) {
    if (accumulate) c.noalias() += a.transpose() * b; else c.noalias() = a.transpose() * b;
  } else if (!ta && tb) {
    if (accumulate) c.noalias() += a * b.transpose(); else c.noalias() = a * b.transpose();
  } else {
    if (accumulate) c.noalias() += a.transpose() * b.transpose();
    else c.noalias() = a.transpose() * b.transpose();
  }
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

template <class S>
Table<S> make_table(const char* isa) {
  return Table<S>{&gemm_impl<S>, &bias_activate_impl<S>, &activation_backward_impl<S>, isa};
}

}  // namespace
}  // namespace softkoop::koopman::deep::kernels
