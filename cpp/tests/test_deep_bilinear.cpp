// Bilinear latent dynamics of the deep Koopman autoencoder (z⁺ = K z + B u + Σ_i u_i H_i z):
// gradients vs central differences (thesis and state-inclusive networks, batch and layer
// thread splits), the rollout against the recursion written out, and the argument check.
#include <gtest/gtest.h>

#include <random>

#include "softkoop/common/errors.hpp"
#include "deep_test_support.hpp"
#include "softkoop/koopman/deep/trainer.hpp"

using namespace softkoop::koopman::deep;

namespace {

Architecture bilinear_net(bool state_inclusive) {
  Architecture a;
  a.n_outputs = 3;
  a.n_inputs = 2;
  a.encoder = {5, 4};
  a.decoder = {4, 5};
  a.activation = Activation::Tanh;
  a.state_inclusive = state_inclusive;
  a.bilinear = true;
  return a;
}

// H (zero at construction) and every zero block (a state-inclusive network's residual layer)
// drawn at random, so that the bilinear term acts and the metric loss is off its kink.
void randomise_zero_blocks(KoopmanAutoencoder<double>& model, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 0.3);
  for (const auto& b : model.layout()) {
    auto seg = model.parameters().segment(b.offset, b.rows * b.cols);
    if (b.name == "H" || seg.isZero(0))
      for (Index i = 0; i < seg.size(); ++i) seg[i] = n(rng);
  }
}

}  // namespace

class BilinearGradient : public ::testing::TestWithParam<std::tuple<bool, ThreadSplit>> {};

TEST_P(BilinearGradient, MatchesCentralDifferences) {
  const auto [si, split] = GetParam();
  KoopmanAutoencoder<double> model(bilinear_net(si), 5);
  ASSERT_GE(model.bilinear_offset(), 0);
  randomise_zero_blocks(model, 9);
  LossWeights w;
  w.weight_decay = 1e-3;
  w.n_steps = 3;
  Trainer<double> trainer(model, w, 2, split);
  test::expect_gradient_matches_central_differences(model, trainer, test::sine_data(3, 8, 3, 4));
}

INSTANTIATE_TEST_SUITE_P(Networks, BilinearGradient,
                         ::testing::Values(std::make_tuple(false, ThreadSplit::Batch),
                                           std::make_tuple(true, ThreadSplit::Batch),
                                           std::make_tuple(false, ThreadSplit::Layers)));

TEST(DeepBilinear, RolloutIsTheRecursion) {
  KoopmanAutoencoder<double> model(bilinear_net(false), 3);
  randomise_zero_blocks(model, 2);
  const Index N = model.latent(), m = 2, T = 6;
  MatT<double> z0 = MatT<double>::Random(N, 2), U = MatT<double>::Random(m, 2 * T);
  const MatT<double> Z = model.rollout_latent(z0, U, T);
  const auto K = model.koopman_matrix();
  const auto B = model.input_matrix();
  const auto H = model.bilinear_matrix();
  for (Index b = 0; b < 2; ++b) {
    VecT<double> z = z0.col(b);
    for (Index t = 0; t < T; ++t) {
      const VecT<double> u = U.col(b * T + t);
      VecT<double> next = K * z + B * u;
      for (Index i = 0; i < m; ++i) next += u[i] * (H.middleCols(i * N, N) * z);
      z = next;
      EXPECT_LE((Z.col(b * (T + 1) + t + 1) - z).norm(), 1e-12 * (1 + z.norm()));
    }
  }
}

TEST(DeepBilinear, NeedsInputs) {
  Architecture a = bilinear_net(false);
  a.n_inputs = 0;
  EXPECT_THROW(KoopmanAutoencoder<double>(a, 0), softkoop::InvalidArgument);
}
