#pragma once
// The two sweeps of BandedBlockLU::solve (banded_block_lu.hpp), written once and compiled per
// ISA: for the baseline in banded_block_lu.cpp and for AVX2 + FMA in banded_block_lu_avx2.cpp.
// Plain loops over contiguous block columns (no Eigen, no standard library), so that an ISA
// unit instantiates nothing shared with the portable code; internal linkage in each unit.

namespace softkoop::linalg::block_solve {

/// The sweeps' signature (see solve_blocks below).
using SolveFn = void (*)(int nb, const double* g, const double* l, const double* v, double* x);
/// The AVX2 + FMA build (banded_block_lu_avx2.cpp), nullptr if this compiler cannot build it.
SolveFn avx2_solve();

namespace {

constexpr int kB = 12;  // BandedBlockLU::kBlock

// x (nb·kB entries) ← A⁻¹ x from the factors g = S⁻¹, l = L, v = V (kB x kB column-major per
// block). Each block's product runs over columns: the kB-long column updates are independent
// across rows, so they vectorise, and the serial dependency is one block product per block.
inline void solve_blocks(int nb, const double* g, const double* l, const double* v, double* x) {
  double prev[kB] = {};
  for (int m = 0; m < nb; ++m) {
    const double* gm = g + static_cast<long>(m) * kB * kB;
    const double* lm = l + static_cast<long>(m) * kB * kB;
    double* xm = x + static_cast<long>(m) * kB;
    double y[kB] = {};
    for (int j = 0; j < kB; ++j) {
      const double bj = xm[j], pj = prev[j];
      for (int r = 0; r < kB; ++r) y[r] += gm[j * kB + r] * bj - lm[j * kB + r] * pj;
    }
    for (int r = 0; r < kB; ++r) xm[r] = prev[r] = y[r];
  }
  double next[kB] = {};
  for (int m = nb - 1; m >= 0; --m) {
    const double* vm = v + static_cast<long>(m) * kB * kB;
    double* xm = x + static_cast<long>(m) * kB;
    double y[kB];
    for (int r = 0; r < kB; ++r) y[r] = xm[r];
    for (int j = 0; j < kB; ++j) {
      const double nj = next[j];
      for (int r = 0; r < kB; ++r) y[r] -= vm[j * kB + r] * nj;
    }
    for (int r = 0; r < kB; ++r) xm[r] = next[r] = y[r];
  }
}

}  // namespace
}  // namespace softkoop::linalg::block_solve
