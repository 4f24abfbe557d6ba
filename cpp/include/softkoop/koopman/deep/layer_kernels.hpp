#pragma once
// The dense kernels of detail/deep_kernels.hpp with every call split across the threads of a WorkerPool
// ("layer split": all threads work on the same layer, each on a block of its output), for
// networks whose layers are wide enough that one call costs far more than a fork-join of the
// pool (the thesis grid network: 1616-wide layers, 1–2 GFLOP per call at batch 128).
//
// Why not only split the minibatch (trainer.hpp's batch split): with two threads each thread
// then computes every weight gradient ∂W = g xᵀ over half the batch into its own buffer, so the
// 16 M-entry gradient is written twice and summed in a serial pass, every weight matrix is
// packed by both threads, and each GEMM sees half the columns. Splitting the output of each
// call instead keeps the full batch in every product and the parameter-sized passes (zeroing,
// Adam) split into ranges.
//
// Results do not depend on the thread count (bitwise): every entry of an output is computed by
// the same code as in the unsplit call. Products are split into row blocks of op(A) (or column
// blocks of C) whose boundaries are multiples of the build's packet (align()), so packet and
// tail positions stay those of the unsplit call; row blocks are used only
// when every block keeps gemm's in-place/packed decision (detail/deep_kernels.hpp), which fixes how the k
// sum is sliced. Element-wise passes are split at multiples of align() likewise. Calls below a
// size threshold, and the Aᵀ Bᵀ product (Eigen's GEMM, unused in training), are not split.

#include <functional>

#include "softkoop/detail/deep_kernels.hpp"
#include "softkoop/koopman/deep/worker_pool.hpp"

namespace softkoop::koopman::deep {

template <class S>
class LayerKernels {
 public:
  using Index = kernels::Index;

  /// pool == nullptr or a pool of one thread: every call runs on the caller, unsplit.
  LayerKernels(const kernels::Table<S>& table, WorkerPool* pool);

  int threads() const { return pool_ ? pool_->size() : 1; }
  /// Split boundaries are multiples of this many entries: one vector packet of the kernels'
  /// build (64 bytes with AVX-512, a cache line: neighbouring parts of a vector share at most
  /// one line). Finer than a fixed 16 for double: the grid's 816- and 720-row layers split
  /// into equal halves.
  Index align() const { return k_.packet; }
  const kernels::Table<S>& table() const { return k_; }

  /// As kernels::Table (same arguments and results).
  void gemm(bool ta, bool tb, Index m, Index n, Index k, const S* A, Index lda, const S* B,
            Index ldb, S* C, Index ldc, bool accumulate) const;
  void dense_forward(Activation act, Index m, Index n, Index k, const S* W, Index ldw, const S* X,
                     Index ldx, const S* bias, S* out, Index ldo) const;
  void dense_input_grad(Activation act, Index m, Index n, Index k, const S* W, Index ldw,
                        const S* G, Index ldg, const S* a, Index lda, S* out, Index ldo) const;
  void add_row_sums(const S* G, Index rows, Index cols, Index ldg, S* out) const;
  void activation_backward(Activation act, S* g, const S* a, Index size) const;

  /// body(part, begin, end) for the parts of [0, n) (one per thread, contiguous, inner
  /// boundaries multiples of align(); empty parts are skipped), run concurrently; `part` is in
  /// [0, threads()). Runs on the caller alone when n is below `min_split`.
  void for_ranges(Index n, Index min_split,
                  const std::function<void(int, Index, Index)>& body) const;

 private:
  const kernels::Table<S>& k_;
  WorkerPool* pool_;
};

}  // namespace softkoop::koopman::deep
