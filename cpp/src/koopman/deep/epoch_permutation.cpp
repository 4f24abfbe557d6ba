#include "epoch_permutation.hpp"

#include <numeric>
#include <random>
#include <utility>

namespace softkoop::koopman::deep {

namespace {

// SplitMix64 finaliser: decorrelates the generator seeds of neighbouring (seed, epoch) pairs.
std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

}  // namespace

void epoch_permutation(std::uint64_t seed, int epoch, std::vector<Index>& perm) {
  std::iota(perm.begin(), perm.end(), Index(0));
  std::mt19937_64 rng(splitmix64(seed ^ splitmix64(static_cast<std::uint64_t>(epoch))));
  for (std::size_t i = perm.size(); i > 1; --i) {               // Fisher–Yates
    const std::size_t j = static_cast<std::size_t>(rng() % i);  // bias < i / 2^64
    std::swap(perm[i - 1], perm[j]);
  }
}

}  // namespace softkoop::koopman::deep
