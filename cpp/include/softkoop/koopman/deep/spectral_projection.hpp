#pragma once
// Stability constraint of the deep Koopman trainer (FitOptions::koopman_max_norm,
// docs/deep_koopman.md, "Training"): the Frobenius-nearest matrix of spectral norm <= r is the
// one with its singular values clipped at r, and ‖K‖₂ <= r < 1 bounds the spectral radius, so
// the latent rollout z⁺ = K z + B u stays bounded for bounded u at any horizon.

#include "softkoop/koopman/deep/autoencoder.hpp"

namespace softkoop::koopman::deep {

/// Project the (N × N) column-major matrix at K onto {‖K‖₂ <= bound} in place by clipping its
/// singular values at `bound` (> 0). Returns ‖K‖₂ before the projection.
template <class S>
double project_spectral_norm(S* K, Index N, double bound);

}  // namespace softkoop::koopman::deep
