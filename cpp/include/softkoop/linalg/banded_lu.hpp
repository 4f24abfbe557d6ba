#pragma once
// LU factorisation with (threshold) partial row pivoting of a square banded matrix, the algorithm of
// LAPACK dgbtrf/dgbtrs written for the small bandwidths of rod Jacobians (Eigen has no banded
// solver). Cost O(n·kl·(kl + ku)) to factor, O(n·(2kl + ku)) per solve.
//
// Storage: row i keeps the columns [i − kl, i + ku + kl]; the extra kl upper diagonals hold the
// fill-in that row interchanges create (as in LAPACK's band layout, by rows instead of columns).

#include <vector>

namespace softkoop::linalg {

class BandedLU {
 public:
  BandedLU() = default;
  /// An n x n matrix with kl sub- and ku super-diagonals, all zero.
  BandedLU(int n, int kl, int ku) { resize(n, kl, ku); }
  void resize(int n, int kl, int ku);
  void set_zero();

  int size() const { return n_; }
  int lower() const { return kl_; }
  int upper() const { return ku_; }
  /// True if (i, j) lies inside the band of the matrix being assembled (|i − j| within kl/ku).
  bool in_band(int i, int j) const { return j >= i - kl_ && j <= i + ku_; }
  /// Entry (i, j) of the matrix being assembled; (i, j) must be in_band.
  double& at(int i, int j) { return a_[static_cast<std::size_t>(i) * width_ + (j - i + kl_)]; }
  double at(int i, int j) const { return a_[static_cast<std::size_t>(i) * width_ + (j - i + kl_)]; }

  /// Factor in place. Returns false (and leaves the factor unusable) if a pivot is zero or not
  /// finite: the matrix is singular to working precision. pivot_threshold in (0, 1]: rows are
  /// interchanged only where the diagonal entry is below pivot_threshold times the largest one
  /// of its column (1 is classic partial pivoting; smaller values trade a bounded growth factor,
  /// at most 1 + 1/pivot_threshold per elimination step, for fewer interchanges and so less
  /// fill-in: a matrix that needs none is solved with its upper bandwidth ku instead of kl + ku).
  bool factor(double pivot_threshold = 1.0);
  bool factored() const { return factored_; }
  /// True if the last factor() interchanged rows (its solves then use bandwidth kl + ku).
  bool pivoted() const { return pivoted_; }
  /// Solve A x = b in place (b has size()); requires a successful factor().
  void solve(double* b) const;

 private:
  int n_ = 0, kl_ = 0, ku_ = 0, width_ = 1;
  std::vector<double> a_;
  std::vector<int> pivot_;
  std::vector<double> inv_diag_;  // 1 / U(k, k)
  bool factored_ = false;
  bool pivoted_ = false;  // a row interchange was made (fill-in up to kl + ku)
};

}  // namespace softkoop::linalg
