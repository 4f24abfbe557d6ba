// Banded LU with partial pivoting (see banded_lu.hpp).
#include "softkoop/linalg/banded_lu.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "softkoop/common/checks.hpp"

namespace softkoop::linalg {

void BandedLU::resize(int n, int kl, int ku) {
  require(n >= 0 && kl >= 0 && ku >= 0, "BandedLU: size and bandwidths must be >= 0");
  n_ = n;
  kl_ = kl;
  ku_ = ku;
  width_ = 2 * kl + ku + 1;
  a_.assign(static_cast<std::size_t>(n) * width_, 0.0);
  pivot_.assign(n, 0);
  factored_ = false;
}

void BandedLU::set_zero() {
  std::fill(a_.begin(), a_.end(), 0.0);
  factored_ = false;
}

bool BandedLU::factor() {
  factored_ = false;
  const int reach = kl_ + ku_;  // columns a pivot row can touch to its right, fill-in included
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
    pivot_[k] = p;
    const int last_col = std::min(n_ - 1, k + reach);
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
  factored_ = true;
  return true;
}

void BandedLU::solve(double* b) const {
  require(factored_, "BandedLU::solve: factor() must succeed first");
  const int reach = kl_ + ku_;
  for (int k = 0; k < n_; ++k) {  // L y = P b, interchanges in the order they were made
    if (pivot_[k] != k) std::swap(b[k], b[pivot_[k]]);
    const double bk = b[k];
    const int last_row = std::min(n_ - 1, k + kl_);
    for (int i = k + 1; i <= last_row; ++i) b[i] -= at(i, k) * bk;
  }
  for (int i = n_ - 1; i >= 0; --i) {  // U x = y
    double s = b[i];
    const int last_col = std::min(n_ - 1, i + reach);
    for (int j = i + 1; j <= last_col; ++j) s -= at(i, j) * b[j];
    b[i] = s / at(i, i);
  }
}

}  // namespace softkoop::linalg
