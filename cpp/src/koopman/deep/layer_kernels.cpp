#include "softkoop/koopman/deep/layer_kernels.hpp"

#include <algorithm>
#include <utility>

namespace softkoop::koopman::deep {

namespace {

// Below these sizes a call is not split: a fork-join of the pool costs more than splitting a
// product under ~2 MFLOP or an element-wise pass under 32 K entries saves.
constexpr double kMinSplitFlops = 2e6;
constexpr kernels::Index kMinSplitEntries = 1 << 15;

// Part t of T of [0, n): whole blocks of `align` entries, the last part ends at n.
std::pair<kernels::Index, kernels::Index> part(kernels::Index n, kernels::Index align, int T,
                                               int t) {
  const kernels::Index blocks = (n + align - 1) / align;
  const kernels::Index b0 = blocks * t / T, b1 = blocks * (t + 1) / T;
  return {std::min(n, b0 * align), std::min(n, b1 * align)};
}

// True if splitting op(A)'s m rows into the T threads' blocks keeps every block's decision to
// read A in place (unpacked) equal to the whole call's: then the blocks compute exactly what the
// unsplit call does.
template <class S>
bool row_split_is_exact(const kernels::Table<S>& tab, kernels::Index align, int T, bool ta,
                        kernels::Index m, kernels::Index k) {
  const bool whole = kernels::gemm_reads_a_in_place(ta, m, k, tab.packet, sizeof(S));
  for (int t = 0; t < T; ++t) {
    const auto [i0, i1] = part(m, align, T, t);
    if (i1 > i0 && kernels::gemm_reads_a_in_place(ta, i1 - i0, k, tab.packet, sizeof(S)) != whole)
      return false;
  }
  return true;
}

}  // namespace

template <class S>
LayerKernels<S>::LayerKernels(const kernels::Table<S>& table, WorkerPool* pool)
    : k_(table), pool_(pool && pool->size() > 1 ? pool : nullptr) {}

template <class S>
void LayerKernels<S>::for_ranges(Index n, Index min_split,
                                 const std::function<void(int, Index, Index)>& body) const {
  const int T = threads();
  if (T == 1 || n < min_split || n < 2 * align()) {
    if (n > 0) body(0, 0, n);
    return;
  }
  pool_->run([&](int t) {
    const auto [i0, i1] = part(n, align(), T, t);
    if (i1 > i0) body(t, i0, i1);
  });
}

template <class S>
void LayerKernels<S>::gemm(bool ta, bool tb, Index m, Index n, Index k, const S* A, Index lda,
                           const S* B, Index ldb, S* C, Index ldc, bool accumulate) const {
  // Aᵀ Bᵀ (unused in training) runs on Eigen's GEMM, whose blocking depends on the shape: never
  // split it.
  if (threads() == 1 || (ta && tb) || double(m) * double(n) * double(k) < kMinSplitFlops) {
    k_.gemm(ta, tb, m, n, k, A, lda, B, ldb, C, ldc, accumulate);
    return;
  }
  // Row blocks of op(A) (each thread packs only its rows) when every block keeps the unsplit
  // call's in-place decision; otherwise column blocks of C (m and k unchanged).
  if (m >= n && row_split_is_exact(k_, align(), threads(), ta, m, k)) {
    for_ranges(m, 0, [&](int, Index i0, Index i1) {
      k_.gemm(ta, tb, i1 - i0, n, k, ta ? A + i0 * lda : A + i0, lda, B, ldb, C + i0, ldc,
              accumulate);
    });
  } else {
    for_ranges(n, 0, [&](int, Index j0, Index j1) {
      k_.gemm(ta, tb, m, j1 - j0, k, A, lda, tb ? B + j0 : B + j0 * ldb, ldb, C + j0 * ldc, ldc,
              accumulate);
    });
  }
}

template <class S>
void LayerKernels<S>::dense_forward(Activation act, Index m, Index n, Index k, const S* W,
                                    Index ldw, const S* X, Index ldx, const S* bias, S* out,
                                    Index ldo) const {
  // A = W untransposed: row blocks when they keep the in-place decision (the gemm rule above),
  // else column blocks; the bias + activation epilogue is element-wise.
  if (threads() == 1 || double(m) * double(n) * double(k) < kMinSplitFlops) {
    k_.dense_forward(act, m, n, k, W, ldw, X, ldx, bias, out, ldo);
  } else if (row_split_is_exact(k_, align(), threads(), false, m, k)) {
    for_ranges(m, 0, [&](int, Index i0, Index i1) {
      k_.dense_forward(act, i1 - i0, n, k, W + i0, ldw, X, ldx, bias + i0, out + i0, ldo);
    });
  } else {
    for_ranges(n, 0, [&](int, Index j0, Index j1) {
      k_.dense_forward(act, m, j1 - j0, k, W, ldw, X + j0 * ldx, ldx, bias, out + j0 * ldo, ldo);
    });
  }
}

template <class S>
void LayerKernels<S>::dense_input_grad(Activation act, Index m, Index n, Index k, const S* W,
                                       Index ldw, const S* G, Index ldg, const S* a, Index lda,
                                       S* out, Index ldo) const {
  // op(A) = Wᵀ is always packed, so row blocks (columns i0..i1 of W) never change the k slicing.
  if (threads() == 1 || double(m) * double(n) * double(k) < kMinSplitFlops) {
    k_.dense_input_grad(act, m, n, k, W, ldw, G, ldg, a, lda, out, ldo);
    return;
  }
  for_ranges(m, 0, [&](int, Index i0, Index i1) {
    k_.dense_input_grad(act, i1 - i0, n, k, W + i0 * ldw, ldw, G, ldg, a + i0, lda, out + i0, ldo);
  });
}

template <class S>
void LayerKernels<S>::add_row_sums(const S* G, Index rows, Index cols, Index ldg, S* out) const {
  // Each row is summed over the columns in order whatever its block: row blocks are exact.
  if (rows * cols < kMinSplitEntries) {
    k_.add_row_sums(G, rows, cols, ldg, out);
    return;
  }
  for_ranges(rows, 0, [&](int, Index i0, Index i1) {
    k_.add_row_sums(G + i0, i1 - i0, cols, ldg, out + i0);
  });
}

template <class S>
void LayerKernels<S>::activation_backward(Activation act, S* g, const S* a, Index size) const {
  if (act == Activation::Identity) return;
  for_ranges(size, kMinSplitEntries, [&](int, Index i0, Index i1) {
    k_.activation_backward(act, g + i0, a + i0, i1 - i0);
  });
}

template class LayerKernels<float>;
template class LayerKernels<double>;

}  // namespace softkoop::koopman::deep
