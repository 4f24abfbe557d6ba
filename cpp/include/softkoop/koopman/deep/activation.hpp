#pragma once
// Element-wise activations of the deep Koopman autoencoder (koopman_mpc.md §3).
//
// Derivatives are expressed through the layer *output* a = f(x), so the forward pass only has
// to keep outputs: tanh' = 1 - a², ELU' (alpha = 1) = 1 for x > 0 else a + 1 (= eˣ), ReLU' = 1
// for a > 0 else 0 (torch's convention at x = 0), identity' = 1.

#include <Eigen/Core>
#include <cmath>
#include <string>

#include "softkoop/common/errors.hpp"

namespace softkoop::koopman::deep {

enum class Activation { Identity, Tanh, Elu, Relu };

/// Parse "identity" | "linear" | "tanh" | "elu" | "relu" (lower case); throws InvalidArgument.
Activation parse_activation(const std::string& name);
std::string activation_name(Activation a);

/// a = f(a) in place.
template <class Derived>
void apply_activation(Activation act, Eigen::MatrixBase<Derived>& a) {
  using S = typename Derived::Scalar;
  switch (act) {
    case Activation::Identity: return;
    case Activation::Tanh: a = a.array().tanh().matrix(); return;
    case Activation::Elu:
      a = a.unaryExpr([](S x) { return x > S(0) ? x : S(std::expm1(x)); });
      return;
    case Activation::Relu: a = a.cwiseMax(S(0)); return;
  }
}

/// g ⊙= f'(x) given the outputs a = f(x) (backward pass through the activation).
template <class DerivedG, class DerivedA>
void scale_by_derivative(Activation act, Eigen::MatrixBase<DerivedG>& g,
                         const Eigen::MatrixBase<DerivedA>& a) {
  using S = typename DerivedG::Scalar;
  switch (act) {
    case Activation::Identity: return;
    case Activation::Tanh: g.array() *= S(1) - a.array().square(); return;
    case Activation::Elu:
      g.array() *= a.array().unaryExpr([](S y) { return y > S(0) ? S(1) : y + S(1); });
      return;
    case Activation::Relu:
      g.array() *= a.array().unaryExpr([](S y) { return y > S(0) ? S(1) : S(0); });
      return;
  }
}

}  // namespace softkoop::koopman::deep
