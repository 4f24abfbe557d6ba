#include "softkoop/koopman/deep/spectral_projection.hpp"

#include <Eigen/SVD>
#include <cmath>
#include <limits>
#include <type_traits>

#include "softkoop/common/checks.hpp"

namespace softkoop::koopman::deep {

namespace {

// Singular values (descending) and vectors of a square matrix: one-sided Jacobi for small N
// (most accurate), divide and conquer above that. The projection runs after every Adam step
// and costs O(N³); Jacobi's larger constant would make it dominate a wide network's minibatch.
struct Svd {
  Eigen::MatrixXd U, V;
  Eigen::VectorXd s;
};

Svd svd_of(const Eigen::MatrixXd& A, bool vectors) {
  const unsigned opts = vectors ? (Eigen::ComputeFullU | Eigen::ComputeFullV) : 0u;
  Svd out;
  if (A.rows() <= 64) {
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, opts);
    out.s = svd.singularValues();
    if (vectors) out.U = svd.matrixU(), out.V = svd.matrixV();
  } else {
    Eigen::BDCSVD<Eigen::MatrixXd> svd(A, opts);
    out.s = svd.singularValues();
    if (vectors) out.U = svd.matrixU(), out.V = svd.matrixV();
  }
  return out;
}

}  // namespace

template <class S>
double project_spectral_norm(S* K, Index N, double bound) {
  require(bound > 0 && std::isfinite(bound), "koopman_max_norm: must be finite and > 0");
  Eigen::Map<MatT<S>> k(K, N, N);
  // In double even for float networks: clipping must not push σ_max above the bound by rounding.
  const Svd svd = svd_of(k.template cast<double>(), true);
  const double norm = svd.s.size() ? svd.s[0] : 0.0;
  if (norm <= bound) return norm;
  const Eigen::VectorXd clipped = svd.s.cwiseMin(bound);
  k = (svd.U * clipped.asDiagonal() * svd.V.transpose()).template cast<S>();
  // float rounding can leave σ_max a few ulps above the bound; scale it back under with a
  // margin of a few float epsilons (the scaling itself rounds too).
  if constexpr (!std::is_same_v<S, double>) {
    const double after = svd_of(k.template cast<double>(), false).s[0];
    if (after > bound)
      k *= S(bound / after * (1.0 - 8.0 * static_cast<double>(std::numeric_limits<S>::epsilon())));
  }
  return norm;
}

template double project_spectral_norm<float>(float*, Index, double);
template double project_spectral_norm<double>(double*, Index, double);

}  // namespace softkoop::koopman::deep
