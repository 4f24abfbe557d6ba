#include "softkoop/koopman/deep/activation.hpp"

#include "softkoop/common/errors.hpp"

namespace softkoop::koopman::deep {

Activation parse_activation(const std::string& name) {
  if (name == "identity" || name == "linear") return Activation::Identity;
  if (name == "tanh") return Activation::Tanh;
  if (name == "elu") return Activation::Elu;
  if (name == "relu") return Activation::Relu;
  throw InvalidArgument("activation: unknown activation '" + name +
                        "'; use one of 'tanh', 'elu', 'relu', 'identity'");
}

std::string activation_name(Activation a) {
  switch (a) {
    case Activation::Identity: return "identity";
    case Activation::Tanh: return "tanh";
    case Activation::Elu: return "elu";
    case Activation::Relu: return "relu";
  }
  return "identity";
}

}  // namespace softkoop::koopman::deep
