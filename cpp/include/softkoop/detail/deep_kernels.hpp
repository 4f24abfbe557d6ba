#pragma once
// Dense kernels of the autoencoder on raw column-major buffers: GEMM, bias + activation,
// activation backward, and the fused forward / input-gradient passes of a dense layer
// (register-blocked GEMM with the element-wise work in its epilogue, kernels_gemm.hpp).
// Three builds of the same Eigen code exist: a portable one (the
// project's default flags), one for AVX2 + FMA and one for AVX-512; `table<S>()` is the build of
// the active ISA (softkoop/common/isa.hpp, family Deep: capped by SOFTKOOP_ISA or its alias
// SOFTKOOP_DEEP_ISA), so the library stays portable while training gets the vector width of
// the machine. Internal to the core (detail/): the autoencoder's headers need the table type.

#include <cstddef>

#include "softkoop/koopman/deep/activation.hpp"

namespace softkoop::common {
enum class Isa;  // softkoop/common/isa.hpp (not included: the ISA units include this header)
}  // namespace softkoop::common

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
  /// Forward pass of a dense layer, fused: out (m × n) = f(W X + b 1ᵀ) with W (m × k), X
  /// (k × n), b (m); equal to gemm followed by bias_activate.
  void (*dense_forward)(Activation act, Index m, Index n, Index k, const S* W, Index ldw,
                        const S* X, Index ldx, const S* bias, S* out, Index ldo);
  /// Input gradient of a dense layer, fused with the activation derivative of the layer
  /// below: out (m × n) = (Wᵀ G) ⊙ f'(x) given a = f(x) (m × n, lda), W (k × m), G (k × n);
  /// equal to gemm(ta) followed by activation_backward. act = Identity: out = Wᵀ G.
  void (*dense_input_grad)(Activation act, Index m, Index n, Index k, const S* W, Index ldw,
                           const S* G, Index ldg, const S* a, Index lda, S* out, Index ldo);
  /// One Adam update of n parameters in a single pass (adam.hpp):
  /// m += (1−β1)(g − m), v = β2 v + (1−β2) g², θ −= step_size · m / (√v / bc2_sqrt + ε).
  /// Returns whether every g was finite (checked in the same pass: the training loop's
  /// divergence test, which would otherwise read the whole gradient once more).
  bool (*adam_update)(S* theta, const S* g, S* m, S* v, Index n, S beta1, S beta2, S step_size,
                      S bc2_sqrt, S eps);
  /// out (rows) += G 1 (row sums of G, rows × cols, column-major with ldg): the bias gradient.
  void (*add_row_sums)(const S* G, Index rows, Index cols, Index ldg, S* out);
  const char* isa;
  /// Entries of S per vector packet of this build (the unit of the row tails above).
  Index packet;
};

/// Above this size of op(A) (m × k entries of `bytes` each) gemm packs op(A) and blocks k in
/// slices; at or below it, and when op(A) is an untransposed matrix of whole packets
/// (m % packet == 0), op(A) is read in place and k is sliced only when long (64-deep slices
/// for k > 96, kernels_gemm.hpp). The slicing depends on k alone, but the two paths slice
/// differently (256 when packed) and so round differently, so code that splits
/// a product into row blocks (layer_kernels.hpp) keeps this decision unchanged for every block.
inline constexpr std::size_t kGemmInPlaceBytes = 512 * 1024;
constexpr bool gemm_reads_a_in_place(bool ta, Index m, Index k, Index packet, std::size_t bytes) {
  return !ta && m % packet == 0 && static_cast<std::size_t>(m * k) * bytes <= kGemmInPlaceBytes;
}

/// The portable build.
template <class S>
const Table<S>& baseline_table();
/// The AVX2 + FMA build; only run it when common::cpu_runs(Isa::Avx2).
template <class S>
const Table<S>& avx2_table();
/// The AVX-512 F/DQ/VL/BW build; only run it when common::cpu_runs(Isa::Avx512).
template <class S>
const Table<S>& avx512_table();
/// The build for `isa` (the caller checks that the CPU runs it).
template <class S>
const Table<S>& table_for(common::Isa isa);
/// The table used by the autoencoder: table_for(active ISA of the deep family), selected once
/// per process.
template <class S>
const Table<S>& table();

}  // namespace softkoop::koopman::deep::kernels
