#pragma once
// Activations of the deep Koopman autoencoder (docs/theory/koopman.md §5). The element-wise math lives
// in the dense kernels (detail/deep_kernels.hpp); this header is deliberately free of Eigen so that the
// ISA-specific kernel translation units can include it.
//
// Backward passes use the layer *output* a = f(x): tanh' = 1 − a², ELU' (α = 1) = 1 for
// x > 0 else a + 1 (= eˣ), ReLU' = 1 for a > 0 else 0 (torch's convention at 0), identity' = 1.

#include <string>

namespace softkoop::koopman::deep {

enum class Activation { Identity, Tanh, Elu, Relu };

/// Parse "identity" | "linear" | "tanh" | "elu" | "relu"; throws InvalidArgument otherwise.
Activation parse_activation(const std::string& name);
std::string activation_name(Activation a);

}  // namespace softkoop::koopman::deep
