// Banded LU with threshold partial pivoting (see banded_lu.hpp).
#include "softkoop/linalg/banded_lu.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/errors.hpp"

namespace softkoop::linalg {

namespace {

// Σ_t row[t]·x[t] over `len` contiguous entries, with four partial sums so that the additions
// are not one serial dependency chain (the solve is latency bound otherwise).
inline double dot(const double* row, const double* x, int len) {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  int t = 0;
  for (; t + 4 <= len; t += 4) {
    s0 += row[t] * x[t];
    s1 += row[t + 1] * x[t + 1];
    s2 += row[t + 2] * x[t + 2];
    s3 += row[t + 3] * x[t + 3];
  }
  for (; t < len; ++t) s0 += row[t] * x[t];
  return (s0 + s1) + (s2 + s3);
}

}  // namespace

void BandedLU::resize(int n, int kl, int ku) {
  require(n >= 0 && kl >= 0 && ku >= 0, "BandedLU: size and bandwidths must be >= 0");
  n_ = n;
  kl_ = kl;
  ku_ = ku;
  width_ = 2 * kl + ku + 1;
  a_.assign(static_cast<std::size_t>(n) * width_, 0.0);
  pivot_.assign(n, 0);
  inv_diag_.assign(n, 0.0);
  factored_ = false;
}

void BandedLU::set_zero() {
  std::fill(a_.begin(), a_.end(), 0.0);
  factored_ = false;
}

bool BandedLU::factor(double pivot_threshold) {
  require(pivot_threshold > 0.0 && pivot_threshold <= 1.0,
          "BandedLU::factor: pivot_threshold must be in (0, 1]");
  factored_ = false;
  pivoted_ = false;
  // Rows reach column i + ku until an interchange brings a row from further down: fill_col is
  // the furthest column any row can have reached so far (LAPACK allows kl + ku for all rows).
  int fill_col = -1;
  for (int k = 0; k < n_; ++k) {
    const int last_row = std::min(n_ - 1, k + kl_);
    int p = k;
    double best = std::abs(at(k, k));
    for (int i = k + 1; i <= last_row; ++i)
      if (std::abs(at(i, k)) > best) {
        best = std::abs(at(i, k));
        p = i;
      }
    if (!(best > 0.0) || !std::isfinite(best)) return false;
    // Threshold pivoting: keep the diagonal while it is at least pivot_threshold of the largest
    // entry of its column (threshold 1 is classic partial pivoting).
    if (std::abs(at(k, k)) >= pivot_threshold * best) p = k;
    pivot_[k] = p;
    if (p != k) {
      pivoted_ = true;
      fill_col = std::max(fill_col, p + ku_);
    }
    const int last_col = std::min(n_ - 1, std::max(k + ku_, fill_col));
    if (p != k)
      for (int j = k; j <= last_col; ++j) std::swap(at(k, j), at(p, j));
    const double inv = 1.0 / at(k, k);
    for (int i = k + 1; i <= last_row; ++i) {
      const double l = at(i, k) * inv;
      at(i, k) = l;
      if (l == 0.0) continue;
      for (int j = k + 1; j <= last_col; ++j) at(i, j) -= l * at(k, j);
    }
  }
  // The back substitution is a serial chain through the rows: a multiplication by the stored
  // reciprocal instead of a division shortens each link.
  for (int k = 0; k < n_; ++k) inv_diag_[k] = 1.0 / at(k, k);
  factored_ = true;
  return true;
}

void BandedLU::solve(double* b) const {
  if (!factored_)  // not require(): its message string would be built on every call
    throw InvalidArgument("BandedLU::solve: factor() must succeed first");
  // Without an interchange there is no fill-in beyond ku, and L applies row by row on the
  // contiguous rows of the storage.
  const int reach = pivoted_ ? kl_ + ku_ : ku_;
  if (pivoted_) {
    for (int k = 0; k < n_; ++k) {  // L y = P b, interchanges in the order they were made
      if (pivot_[k] != k) std::swap(b[k], b[pivot_[k]]);
      const double bk = b[k];
      const int last_row = std::min(n_ - 1, k + kl_);
      for (int i = k + 1; i <= last_row; ++i) b[i] -= at(i, k) * bk;
    }
  } else {
    // L y = b, row i holds L(i, i − kl .. i − 1). The term of the row just solved is taken
    // last, so that only one multiply-add separates consecutive rows on the critical path.
    for (int i = 1; i < n_; ++i) {
      const int lo = std::max(0, i - kl_);
      const double* row = &a_[static_cast<std::size_t>(i) * width_ + (lo - i + kl_)];
      const int len = i - lo;
      b[i] = (b[i] - dot(row, b + lo, len - 1)) - row[len - 1] * b[i - 1];
    }
  }
  for (int i = n_ - 1; i >= 0; --i) {  // U x = y, row i holds U(i, i .. i + reach)
    const int len = std::min(n_ - 1, i + reach) - i;
    const double* row = &a_[static_cast<std::size_t>(i) * width_ + kl_];
    const double far = len > 1 ? dot(row + 2, b + i + 2, len - 1) : 0.0;
    const double near = len > 0 ? row[1] * b[i + 1] : 0.0;
    b[i] = ((b[i] - far) - near) * inv_diag_[i];
  }
}

}  // namespace softkoop::linalg
