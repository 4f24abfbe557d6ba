#include "softkoop/koopman/linear_model.hpp"

#include <algorithm>

#include "softkoop/common/checks.hpp"
#include "softkoop/common/parallel.hpp"

namespace softkoop::koopman {

namespace {
constexpr Index kBlock = 256;  // steps whose B u_k are formed by one GEMM
}

LinearRollout::LinearRollout(MatX A, MatX B, MatX C)
    : A_(std::move(A)), B_(std::move(B)), C_(std::move(C)) {
  require_square(A_, "A");
  require(A_.rows() >= 1, "A: must be non-empty");
  require_shape(B_, A_.rows(), B_.cols(), "B");
  require_shape(C_, C_.rows(), A_.rows(), "C");
  require_finite(A_, "A");
  require_finite(B_, "B");
  require_finite(C_, "C");
  std::vector<Index> sel;
  for (Index i = 0; i < C_.rows(); ++i) {
    Index one = -1;
    bool ok = true;
    for (Index j = 0; j < C_.cols() && ok; ++j) {
      const double c = C_(i, j);
      if (c == 1.0 && one < 0) one = j;
      else if (c != 0.0) ok = false;
    }
    if (!ok || one < 0) {
      sel.clear();
      break;
    }
    sel.push_back(one);
  }
  if (static_cast<Index>(sel.size()) == C_.rows()) select_ = std::move(sel);
}

namespace {
using RowMap = Eigen::Map<const RowMatX>;
using RowMapMut = Eigen::Map<RowMatX>;
}  // namespace

void LinearRollout::simulate(const double* z0, const double* U, Index T, double* Y) const {
  const Index N = n_state(), m = n_inputs(), p = n_outputs();
  VecX z = Eigen::Map<const VecX>(z0, N);
  VecX zn(N);
  MatX BU(N, std::min<Index>(kBlock, std::max<Index>(T, 1)));
  auto output = [&](const VecX& s, Index k) {
    double* y = Y + k * p;
    if (!select_.empty())
      for (Index i = 0; i < p; ++i) y[i] = s[select_[static_cast<size_t>(i)]];
    else
      Eigen::Map<VecX>(y, p).noalias() = C_ * s;
  };
  output(z, 0);
  for (Index k0 = 0; k0 < T; k0 += kBlock) {
    const Index K = std::min(kBlock, T - k0);
    if (m > 0)
      BU.leftCols(K).noalias() = B_ * RowMap(U + k0 * m, K, m).transpose();
    else
      BU.leftCols(K).setZero();
    for (Index k = 0; k < K; ++k) {
      zn = BU.col(k);
      zn.noalias() += A_ * z;
      z.swap(zn);
      output(z, k0 + k + 1);
    }
  }
}

VecX LinearRollout::final_state(const double* z0, const double* U, Index T) const {
  const Index N = n_state(), m = n_inputs();
  VecX z = Eigen::Map<const VecX>(z0, N), zn(N);
  for (Index k = 0; k < T; ++k) {
    zn.noalias() = A_ * z;
    if (m > 0) zn.noalias() += B_ * Eigen::Map<const VecX>(U + k * m, m);
    z.swap(zn);
  }
  return z;
}

void LinearRollout::simulate_batch(const double* Z0, const double* U, Index batch, Index T,
                                   double* Y, int threads) const {
  const Index N = n_state(), m = n_inputs(), p = n_outputs();
  parallel_for(static_cast<long>(batch), threads, [&](long b, int) {
    simulate(Z0 + b * N, U + b * T * m, T, Y + b * (T + 1) * p);
  });
}

}  // namespace softkoop::koopman
