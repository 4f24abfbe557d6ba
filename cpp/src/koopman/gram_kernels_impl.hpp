#pragma once
// The Gram products of gram_kernels.hpp, written once and compiled by each build
// (gram_kernels_baseline.cpp, and gram_kernels_avx2.cpp inside its ISA region); internal
// linkage, so the builds never share a symbol.
#include <Eigen/Core>
#include <cstddef>

namespace softkoop::koopman::gram {
namespace {

void accumulate_impl(const double* V, std::ptrdiff_t n, std::ptrdiff_t K, double* G,
                     const double* W, std::ptrdiff_t nw, double* H) {
  using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic>;
  const Eigen::Map<const Mat> v(V, n, K);
  Eigen::Map<Mat> g(G, n, n);
  g.selfadjointView<Eigen::Lower>().rankUpdate(v);
  if (nw > 0)
    Eigen::Map<Mat>(H, nw, n).noalias() += Eigen::Map<const Mat>(W, nw, K) * v.transpose();
}

}  // namespace
}  // namespace softkoop::koopman::gram
