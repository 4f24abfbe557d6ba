#pragma once
// LU factorisation of a banded matrix as a block-tridiagonal one, with dense kBlock x kBlock
// blocks: a band whose half bandwidths are at most kBlock only couples neighbouring blocks of
// kBlock unknowns. The block form trades more arithmetic than the banded LU (BandedLU) for
// dense, contiguous block products, which vectorise; the banded LU's solve is a serial chain of
// scalar multiply-adds through the rows.
//
// Block Thomas algorithm (Golub & Van Loan, Matrix Computations, 4th ed., §4.5.3), with the
// diagonal blocks' inverses formed explicitly so that both sweeps of a solve are block
// matrix-vector products:
//   S_0 = A_00,  S_m = A_mm − A_m,m−1 V_m−1,  V_m = S_m⁻¹ A_m,m+1,  L_m = S_m⁻¹ A_m,m−1
//   forward   y_m = S_m⁻¹ b_m − L_m y_m−1,   backward  x_m = y_m − V_m x_m+1.
// The diagonal blocks are inverted with partial pivoting inside the block; there is no
// interchange between blocks, which is stable for the matrices this is meant for (block
// diagonally dominant or symmetric positive definite after equilibration, as the implicit rod
// stepper's Jacobian: docs/implicit.md). The last block is padded with the identity.

#include <vector>

#include "softkoop/common/isa.hpp"
#include "softkoop/linalg/banded_lu.hpp"

namespace softkoop::linalg {

class BandedBlockLU {
 public:
  /// Block size; the matrix's half bandwidths must be at most this.
  static constexpr int kBlock = 12;

  /// Factor the (unfactored) band matrix `a` (its entries as assembled with BandedLU::at; a
  /// itself is not modified). Returns false, leaving the factor unusable, if a diagonal block
  /// S_m is singular to working precision or an entry is not finite. Throws InvalidArgument if
  /// a's half bandwidths exceed kBlock.
  bool factor(const BandedLU& a);
  bool factored() const { return factored_; }
  int size() const { return n_; }
  /// Solve A x = b in place (b has size()); requires a successful factor(). Uses an internal
  /// workspace: one object must not solve from two threads at once.
  void solve(double* b) const;
  /// solve() with the sweeps compiled for `isa` (the baseline build if this build has none for
  /// it); for tests comparing the builds. `isa` must run on this CPU.
  void solve_with(common::Isa isa, double* b) const;

 private:
  using SolveFn = void (*)(int, const double*, const double*, const double*, double*);
  void sweep(SolveFn fn, double* b) const;

  int n_ = 0, nb_ = 0;
  // per block, kBlock x kBlock column-major: S_m⁻¹, L_m, V_m
  std::vector<double> g_, l_, v_;
  mutable std::vector<double> work_;  // the padded right-hand side
  bool factored_ = false;
};

}  // namespace softkoop::linalg
