// State-inclusive deep Koopman network (autoencoder.hpp: z = [x̂; φ(x̂)], Koopman bias c,
// ŷ = x̂[0:p] + r(φ)): gradients vs central differences with and without the residual MLP and
// with 1 and 2 threads, the exact initial selection, the latent rollout with the bias, and the
// architecture checks.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "softkoop/common/errors.hpp"
#include "deep_test_support.hpp"
#include "softkoop/koopman/deep/trainer.hpp"

using namespace softkoop::koopman::deep;
using softkoop::InvalidArgument;

namespace {

// x̂ of width 5 whose first 2 rows are the decoded outputs, 2 inputs.
Architecture inclusive(bool residual) {
  Architecture a;
  a.n_outputs = 5;
  a.n_inputs = 2;
  a.encoder = {6, 4};
  if (residual) a.decoder = {4, 3};
  a.activation = Activation::Tanh;
  a.state_inclusive = true;
  a.n_decoded = 2;
  return a;
}

TrajectoryWindows<double> data(int n_traj, Index T, int S, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  MatT<double> Y(5, n_traj * (T + 1)), U(2, n_traj * T);
  for (Index i = 0; i < Y.size(); ++i) Y.data()[i] = u(rng);
  for (Index i = 0; i < U.size(); ++i) U.data()[i] = u(rng);
  return TrajectoryWindows<double>(Y, U, std::vector<Index>(n_traj, T), S);
}

void randomise(KoopmanAutoencoder<double>& model, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01;
  for (Index i = 0; i < model.n_parameters(); ++i) model.parameters()[i] = 0.4 * n01(rng);
}

}  // namespace

class InclusiveGradient : public ::testing::TestWithParam<std::tuple<bool, int>> {};

TEST_P(InclusiveGradient, MatchesCentralDifferences) {
  const auto [residual, threads] = GetParam();
  KoopmanAutoencoder<double> model(inclusive(residual), 3);
  randomise(model, 11);
  LossWeights w;
  w.weight_decay = 1e-2;
  w.n_steps = 3;
  Trainer<double> trainer(model, w, threads);
  test::expect_gradient_matches_central_differences(model, trainer, data(2, 8, 3, 5));
}

INSTANTIATE_TEST_SUITE_P(Residual, InclusiveGradient,
                         ::testing::Values(std::make_tuple(true, 1), std::make_tuple(true, 2),
                                           std::make_tuple(false, 1)));

TEST(DeepInclusive, StartsAsTheExactSelectionAndRollsOutWithTheBias) {
  KoopmanAutoencoder<double> model(inclusive(true), 1);
  EXPECT_EQ(model.latent(), 5 + 4);
  ASSERT_GE(model.koopman_bias_offset(), 0);
  MatT<double> X = MatT<double>::Random(5, 7);
  const MatT<double> Z = model.encode(X);
  ASSERT_EQ(Z.rows(), 9);
  EXPECT_EQ((Z.topRows(5) - X).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((model.decode(Z) - X.topRows(2)).cwiseAbs().maxCoeff(), 0.0);
  // z1 = K z0 + B u0 + c with a non-zero c.
  randomise(model, 2);
  const MatT<double> Z0 = model.encode(X.leftCols(1));
  MatT<double> U = MatT<double>::Random(2, 1);
  const MatT<double> out = model.rollout_latent(Z0, U, 1);
  const Eigen::Map<const VecT<double>> c(model.parameters().data() + model.koopman_bias_offset(),
                                         9);
  const VecT<double> want =
      model.koopman_matrix() * Z0.col(0) + model.input_matrix() * U.col(0) + c;
  EXPECT_LE((out.col(1) - want).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(DeepInclusive, ThesisNetworkHasNoBiasAndArchitectureChecks) {
  Architecture a = inclusive(true);
  a.state_inclusive = false;
  a.n_decoded = 0;
  a.decoder = {4, 3};
  KoopmanAutoencoder<double> thesis(a, 1);
  EXPECT_EQ(thesis.koopman_bias_offset(), -1);
  EXPECT_EQ(thesis.latent(), 4);
  Architecture bad = inclusive(true);
  bad.n_decoded = 6;
  EXPECT_THROW(bad.validate(), InvalidArgument);
  bad = inclusive(false);
  bad.state_inclusive = false;
  bad.n_decoded = 0;
  EXPECT_THROW(bad.validate(), InvalidArgument);  // empty decoder needs state_inclusive
  bad = inclusive(true);
  bad.decoder = {5, 3};
  EXPECT_THROW(bad.validate(), InvalidArgument);  // residual input = φ width 4
}
