#pragma once
// The learned rows of a Koopman step, out = W [z; u], as one small matrix-vector product.
//
// Why not Eigen: the core is compiled for the baseline x86-64 ISA (no -march=native), so Eigen's
// GEMV runs on SSE2. At the sizes of a one-step Koopman call (N = 47, 18 learned rows) that
// product is most of the call, so it is compiled here once per ISA (AVX-512F, AVX2, baseline)
// and picked at run time, like the rod and deep kernels.
//
// Determinism: the summation order is fixed by the algorithm, not the CPU (rows in blocks of two
// vectors of the ISA's width, then one; the columns of z, then those of u, each added to partial
// sum j mod 4; the four combined as (s0 + s1) + (s2 + s3)). The AVX-512 and AVX2 kernels use
// FMA and give the same bits as each other; the baseline kernel rounds each product separately,
// so it differs from them by ordinary round-off (relative 1e-16 per term), as it does from a
// plain left-to-right dot product.

#include <vector>

#include "softkoop/common/types.hpp"

namespace softkoop::koopman {

/// W packed column-major with a row stride `ld` (a multiple of 8, rows >= `rows` zero-padded),
/// columns 0..N-1 multiply z (N) and N..N+m-1 multiply u (m). Writes out[0..rows).
/// Packs with pack_dense_rows; reads no element of `out` before writing it.
struct DenseRows {
  std::vector<double> W;  // ld x (N + m), column-major
  Index rows = 0, ld = 0, N = 0, m = 0;

  void apply(const double* z, const double* u, double* out) const;
};

/// Pack the rows `Ad` (rows x N) and `Bd` (rows x m) for DenseRows::apply.
DenseRows pack_dense_rows(const MatX& Ad, const MatX& Bd);

/// Name of the kernel DenseRows::apply runs on this CPU ("avx512", "avx2" or "baseline").
const char* dense_rows_isa();

/// DenseRows::apply on a named kernel ("avx512", "avx2", "baseline"), for tests that compare the
/// kernels with each other. Returns false (out untouched) if this CPU cannot run it.
bool apply_dense_rows_on(const char* isa, const DenseRows& d, const double* z, const double* u,
                         double* out);

}  // namespace softkoop::koopman
