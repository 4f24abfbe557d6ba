#pragma once
// The minibatch order of the deep Koopman trainer (internal to cpp/src/koopman/deep).

#include <cstdint>
#include <vector>

#include "softkoop/koopman/deep/autoencoder.hpp"

namespace softkoop::koopman::deep {

/// Fill `perm` (its size is the number of windows) with the shuffled window order of epoch
/// `epoch` (1-based). The permutation depends only on (seed, epoch): resuming from a
/// checkpoint after epoch e − 1 replays exactly the minibatches an uninterrupted run sees.
void epoch_permutation(std::uint64_t seed, int epoch, std::vector<Index>& perm);

}  // namespace softkoop::koopman::deep
