#pragma once
// Dense kernels of the autoencoder on raw column-major buffers: GEMM, bias + activation,
// activation backward. Two builds of the same Eigen code exist: a portable one (the project's
// default flags) and one compiled for AVX2 + FMA; `table<S>()` picks the AVX2 build when the
// CPU supports it (checked once at run time), so the library stays portable while training
// gets the vector width of the machine. SOFTKOOP_DEEP_ISA=generic in the environment forces
// the portable build (used to compare both). An AVX-512 build of Eigen 3.4 was measured no
// faster for these layer sizes (2.83 vs 2.81 ms per arm minibatch, float64) and is not kept.

#include <cstddef>

#include "softkoop/koopman/deep/activation.hpp"

namespace softkoop::koopman::deep::kernels {

using Index = std::ptrdiff_t;  // = Eigen::Index

template <class S>
struct Table {
  /// C (m × n) = op(A) op(B), or C += op(A) op(B) when accumulate; op(X) = Xᵀ if t*.
  /// All matrices column-major with leading dimensions lda, ldb, ldc.
  void (*gemm)(bool ta, bool tb, Index m, Index n, Index k, const S* A, Index lda, const S* B,
               Index ldb, S* C, Index ldc, bool accumulate);
  /// a (rows × cols, contiguous) = f(a + bias 1ᵀ).
  void (*bias_activate)(Activation act, S* a, Index rows, Index cols, const S* bias);
  /// g ⊙= f'(x), given the outputs a = f(x) (both `size` contiguous entries).
  void (*activation_backward)(Activation act, S* g, const S* a, Index size);
  const char* isa;
};

template <class S> const Table<S>& generic_table();
/// The AVX2/FMA build; only call when cpu_has_avx2_fma() is true.
template <class S> const Table<S>& avx2_table();
bool cpu_has_avx2_fma();
/// The table used by the autoencoder (selected once per process).
template <class S> const Table<S>& table();

}  // namespace softkoop::koopman::deep::kernels
