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
// identity on the padding rows beyond a.size().
Block block_of(const BandedLU& a, int bi, int bj) {
  Block out = Block::Zero();
  const int n = a.size();
  for (int r = 0; r < kB; ++r) {
    const int i = bi * kB + r;
    for (int c = 0; c < kB; ++c) {
      const int j = bj * kB + c;
      if (i < n && j < n) {
        if (a.in_band(i, j)) out(r, c) = a.at(i, j);
      } else if (i == j) {
        out(r, c) = 1.0;
      }
    }
  }
  return out;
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
  Block v_prev = Block::Zero();
  for (int m = 0; m < nb_; ++m) {
    Block s = block_of(a, m, m);
    Block lower = Block::Zero();
    if (m > 0) {
      lower = block_of(a, m, m - 1);
      s.noalias() -= lower * v_prev;
    }
    if (!s.allFinite()) return false;
    const Eigen::PartialPivLU<Block> lu(s);
    // singular to working precision: a pivot of U that is zero or negligible against the
    // block's largest entry
    const double pivot_floor = 1e-14 * s.cwiseAbs().maxCoeff();
    if (!(lu.matrixLU().diagonal().cwiseAbs().minCoeff() > pivot_floor)) return false;
    const Block s_inv = lu.inverse();
    Block lm = s_inv * lower;
    Block vm = Block::Zero();
    if (m + 1 < nb_) vm.noalias() = s_inv * block_of(a, m, m + 1);
    if (!s_inv.allFinite() || !lm.allFinite() || !vm.allFinite()) return false;
    const std::size_t off = static_cast<std::size_t>(m) * kB * kB;
    std::copy(s_inv.data(), s_inv.data() + kB * kB, g_.begin() + off);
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
