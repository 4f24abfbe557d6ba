// Block-tridiagonal LU of a banded matrix (see banded_block_lu.hpp).
#include "softkoop/linalg/banded_block_lu.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "banded_block_solve_impl.hpp"
#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"
#include "softkoop/common/isa.hpp"

namespace softkoop::linalg {

namespace {

constexpr int kB = BandedBlockLU::kBlock;
static_assert(kB == block_solve::kB, "the sweeps' block size is BandedBlockLU::kBlock");
using Block = Eigen::Matrix<double, kB, kB>;

// The sweeps compiled for `isa`, or the baseline ones if there is no such build.
block_solve::SolveFn solve_for(common::Isa isa) {
  if (isa >= common::Isa::Avx2)
    if (block_solve::SolveFn f = block_solve::avx2_solve()) return f;
  return &block_solve::solve_blocks;
}

// The sweeps for the widest ISA allowed (read once: the ISA cap is fixed per process).
block_solve::SolveFn solve_fn() {
  static const block_solve::SolveFn fn = solve_for(common::active_isa());
  return fn;
}

// Block (bi, bj) of the band matrix a, entries outside the band or the matrix zero, and the
// identity on the padding rows beyond a.size(). Visits the band's entries only.
void block_of(const BandedLU& a, int bi, int bj, Block& out) {
  out.setZero();
  const int n = a.size();
  for (int r = 0; r < kB; ++r) {
    const int i = bi * kB + r;
    if (i >= n) {
      if (bi == bj) out(r, r) = 1.0;
      continue;
    }
    const int lo = std::max({bj * kB, i - a.lower(), 0});
    const int hi = std::min({bj * kB + kB - 1, i + a.upper(), n - 1});
    for (int j = lo; j <= hi; ++j) out(r, j - bj * kB) = a.at(i, j);
  }
}

// s ← s⁻¹ by Gauss–Jordan elimination with partial pivoting (row interchanges, undone on the
// columns at the end). Returns false if a pivot is not above `floor` or not finite. Written
// out because Eigen routes 12 x 12 triangular solves and products through its blocked GEMM,
// whose packing costs more than the arithmetic at this size.
bool invert_in_place(Block& s, double floor) {
  int perm[kB];
  for (int k = 0; k < kB; ++k) {
    int p = k;
    for (int i = k + 1; i < kB; ++i)
      if (std::abs(s(i, k)) > std::abs(s(p, k))) p = i;
    const double piv = s(p, k);
    if (!(std::abs(piv) > floor) || !std::isfinite(piv)) return false;
    perm[k] = p;
    if (p != k) s.row(p).swap(s.row(k));
    const double inv = 1.0 / piv;
    s(k, k) = 1.0;
    s.row(k) *= inv;
    for (int i = 0; i < kB; ++i) {
      if (i == k) continue;
      const double f = s(i, k);
      if (f == 0.0) continue;
      s(i, k) = 0.0;
      s.row(i) -= f * s.row(k);
    }
  }
  for (int k = kB - 1; k >= 0; --k)
    if (perm[k] != k) s.col(k).swap(s.col(perm[k]));
  return true;
}

}  // namespace

bool BandedBlockLU::factor(const BandedLU& a) {
  require(a.lower() <= kB && a.upper() <= kB,
          "BandedBlockLU::factor: the half bandwidths must be at most kBlock (12)");
  factored_ = false;
  n_ = a.size();
  nb_ = (n_ + kB - 1) / kB;
  const std::size_t len = static_cast<std::size_t>(nb_) * kB * kB;
  g_.resize(len);
  l_.resize(len);
  v_.resize(len);
  work_.assign(static_cast<std::size_t>(nb_) * kB, 0.0);
  Block v_prev = Block::Zero(), s, lower, upper, lm, vm;
  for (int m = 0; m < nb_; ++m) {
    block_of(a, m, m, s);
    lower.setZero();
    if (m > 0) {
      block_of(a, m, m - 1, lower);
      s -= lower.lazyProduct(v_prev);
    }
    if (!s.allFinite()) return false;
    // singular to working precision: a pivot negligible against the block's largest entry
    if (!invert_in_place(s, 1e-14 * s.cwiseAbs().maxCoeff())) return false;
    lm = s.lazyProduct(lower);
    vm.setZero();
    if (m + 1 < nb_) {
      block_of(a, m, m + 1, upper);
      vm = s.lazyProduct(upper);
    }
    if (!lm.allFinite() || !vm.allFinite()) return false;
    const std::size_t off = static_cast<std::size_t>(m) * kB * kB;
    std::copy(s.data(), s.data() + kB * kB, g_.begin() + off);
    std::copy(lm.data(), lm.data() + kB * kB, l_.begin() + off);
    std::copy(vm.data(), vm.data() + kB * kB, v_.begin() + off);
    v_prev = vm;
  }
  factored_ = true;
  return true;
}

void BandedBlockLU::solve(double* b) const { sweep(solve_fn(), b); }

void BandedBlockLU::solve_with(common::Isa isa, double* b) const {
  require(common::cpu_runs(isa), "BandedBlockLU::solve_with: this CPU cannot run that ISA");
  sweep(solve_for(isa), b);
}

void BandedBlockLU::sweep(SolveFn fn, double* b) const {
  if (!factored_)  // not require(): its message string would be built on every call
    throw InvalidArgument("BandedBlockLU::solve: factor() must succeed first");
  std::copy(b, b + n_, work_.begin());  // the padding stays zero: its rows are the identity
  fn(nb_, g_.data(), l_.data(), v_.data(), work_.data());
  std::copy(work_.begin(), work_.begin() + n_, b);
}

}  // namespace softkoop::linalg
