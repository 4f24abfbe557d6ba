#pragma once
// Argument checks used at the edges of the core. Release builds silence eigen_assert, so
// every public entry point validates sizes and finiteness itself and throws InvalidArgument
// with a message that says what was expected and what was received.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "softkoop/common/errors.hpp"

namespace softkoop {

/// Throw InvalidArgument(message) unless cond holds.
inline void require(bool cond, const std::string& message) {
  if (!cond) throw InvalidArgument(message);
}

/// Require an exact shape; name is the argument name used in the message.
template <class Derived>
void require_shape(const Eigen::DenseBase<Derived>& a, Eigen::Index rows, Eigen::Index cols,
                   const std::string& name) {
  if (a.rows() != rows || a.cols() != cols) {
    std::ostringstream os;
    os << name << ": expected shape (" << rows << ", " << cols << "), got (" << a.rows() << ", "
       << a.cols() << ")";
    throw InvalidArgument(os.str());
  }
}

/// Require every entry to be finite (no NaN/inf); reports the first offending index.
template <class Derived>
void require_finite(const Eigen::DenseBase<Derived>& a, const std::string& name) {
  for (Eigen::Index j = 0; j < a.cols(); ++j)
    for (Eigen::Index i = 0; i < a.rows(); ++i)
      if (!std::isfinite(a(i, j))) {
        std::ostringstream os;
        os << name << ": entry (" << i << ", " << j << ") is not finite (" << a(i, j)
           << "); remove NaN/inf values";
        throw InvalidArgument(os.str());
      }
}

/// Require a square matrix.
template <class Derived>
void require_square(const Eigen::DenseBase<Derived>& a, const std::string& name) {
  if (a.rows() != a.cols()) {
    std::ostringstream os;
    os << name << ": expected a square matrix, got (" << a.rows() << ", " << a.cols() << ")";
    throw InvalidArgument(os.str());
  }
}

/// Require a symmetric matrix: max |A - Aᵀ| ≤ 1e-10 · max(1, max |A|). Weights and covariances
/// given by users are often symmetric only to print precision, hence the relative tolerance.
template <class Derived>
void require_symmetric(const Eigen::MatrixBase<Derived>& a, const std::string& name) {
  const double scale = std::max(1.0, a.cwiseAbs().maxCoeff());
  const double asym = (a - a.transpose()).cwiseAbs().maxCoeff();
  if (asym > 1e-10 * scale) {
    std::ostringstream os;
    os << name << ": matrix is not symmetric (max |X - X^T| = " << asym << "); pass (X + X.T) / 2";
    throw InvalidArgument(os.str());
  }
}

}  // namespace softkoop
