// Deep Koopman autoencoder core: gradients vs central differences, Adam, kernels, worker pool,
// windows and argument checks, divergence handling.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "softkoop/common/errors.hpp"
#include "softkoop/common/isa.hpp"
#include "deep_test_support.hpp"
#include "softkoop/koopman/deep/trainer.hpp"

using namespace softkoop::koopman::deep;
using softkoop::InvalidArgument;

namespace {

Architecture tiny(Activation act) {
  Architecture a;
  a.n_outputs = 3;
  a.n_inputs = 2;
  a.encoder = {5, 4};
  a.decoder = {4, 5};
  a.activation = act;
  return a;
}

// n_traj trajectories of T steps, smooth outputs and random inputs, stacked column-wise.
TrajectoryWindows<double> data(int n_traj, Index T, int S, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  MatT<double> Y(3, n_traj * (T + 1)), U(2, n_traj * T);
  for (Index j = 0; j < Y.cols(); ++j)
    for (Index i = 0; i < 3; ++i) Y(i, j) = std::sin(0.3 * j + i) + 0.1 * u(rng);
  for (Index j = 0; j < U.cols(); ++j)
    for (Index i = 0; i < 2; ++i) U(i, j) = u(rng);
  return TrajectoryWindows<double>(Y, U, std::vector<Index>(n_traj, T), S);
}

}  // namespace

class GradientCheck : public ::testing::TestWithParam<std::tuple<Activation, int>> {};

TEST_P(GradientCheck, MatchesCentralDifferences) {
  const auto [act, S] = GetParam();
  KoopmanAutoencoder<double> model(tiny(act), 7);
  LossWeights w;
  w.lambda1 = 3.0;
  w.lambda2 = 0.4;
  w.weight_decay = 1e-2;
  w.n_steps = S;
  Trainer<double> trainer(model, w, 2);
  test::expect_gradient_matches_central_differences(model, trainer, data(2, 9, S, 3));
}

INSTANTIATE_TEST_SUITE_P(Activations, GradientCheck,
                         ::testing::Values(std::make_tuple(Activation::Tanh, 1),
                                           std::make_tuple(Activation::Elu, 3),
                                           std::make_tuple(Activation::Relu, 2),
                                           std::make_tuple(Activation::Identity, 1)));

TEST(DeepAdam, MatchesTheBiasCorrectedFormula) {
  AdamOptions opt;
  opt.lr = 0.1;
  VecT<double> theta(2), g(2);
  theta << 1.0, -2.0;
  AdamState<double> adam;
  double m = 0, v = 0, x = 1.0;
  for (int t = 1; t <= 3; ++t) {
    g << 2.0 * theta[0], 0.5;
    const double gx = 2.0 * x;
    adam.update(theta, g, opt);
    m = 0.9 * m + 0.1 * gx;
    v = 0.999 * v + 0.001 * gx * gx;
    x -= 0.1 * (m / (1 - std::pow(0.9, t))) / (std::sqrt(v / (1 - std::pow(0.999, t))) + 1e-8);
    EXPECT_NEAR(theta[0], x, 1e-15);
  }
  EXPECT_EQ(adam.step, 3);
  // A constant gradient moves a parameter by ~lr per step (|m̂| / √v̂ = 1).
  EXPECT_NEAR(theta[1], -2.0 - 0.3, 1e-6);
}

class DeepKernels : public ::testing::TestWithParam<int> {};

TEST_P(DeepKernels, VectorBuildsAgreeWithGeneric) {
  const bool avx512 = GetParam() == 512;
  if (!softkoop::common::cpu_runs(avx512 ? softkoop::common::Isa::Avx512
                                         : softkoop::common::Isa::Avx2))
    GTEST_SKIP() << "this CPU lacks the instruction set";
  const auto& fast = avx512 ? kernels::avx512_table<double>() : kernels::avx2_table<double>();
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n01;
  const Index m = 37, k = 29, n = 53;
  MatT<double> A(m, k), B(k, n), C1(m, n), C2(m, n);
  for (Index i = 0; i < A.size(); ++i) A.data()[i] = n01(rng);
  for (Index i = 0; i < B.size(); ++i) B.data()[i] = n01(rng);
  kernels::baseline_table<double>().gemm(false, false, m, n, k, A.data(), m, B.data(), k, C1.data(),
                                         m, false);
  fast.gemm(false, false, m, n, k, A.data(), m, B.data(), k, C2.data(), m, false);
  EXPECT_LE((C1 - C2).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((C1 - A * B).cwiseAbs().maxCoeff(), 1e-12);
  for (Activation act : {Activation::Tanh, Activation::Elu, Activation::Relu}) {
    MatT<double> X = C1, Y = C1;
    VecT<double> b = VecT<double>::Constant(m, 0.25);
    kernels::baseline_table<double>().bias_activate(act, X.data(), m, n, b.data());
    fast.bias_activate(act, Y.data(), m, n, b.data());
    EXPECT_LE((X - Y).cwiseAbs().maxCoeff(), 1e-14) << activation_name(act);
    const double x0 = C1(0, 0) + 0.25;
    const double want = act == Activation::Tanh  ? std::tanh(x0)
                        : act == Activation::Elu ? (x0 > 0 ? x0 : std::expm1(x0))
                                                 : std::max(x0, 0.0);
    EXPECT_NEAR(Y(0, 0), want, 1e-15);
  }
}

INSTANTIATE_TEST_SUITE_P(Isa, DeepKernels, ::testing::Values(2, 512));

TEST(DeepWorkerPool, RunsEveryThreadAndRethrows) {
  WorkerPool pool(3);
  std::atomic<int> mask{0};
  for (int rep = 0; rep < 50; ++rep) {
    mask = 0;
    pool.run([&](int t) { mask |= 1 << t; });
    EXPECT_EQ(mask.load(), 7);
  }
  EXPECT_THROW(pool.run([](int t) {
    if (t == 2) throw std::runtime_error("boom");
  }),
               std::runtime_error);
  pool.run([&](int t) { mask |= 1 << t; });  // still usable after an exception
}

TEST(DeepArguments, RejectBadShapesAndData) {
  Architecture a = tiny(Activation::Tanh);
  a.decoder = {3, 5};
  EXPECT_THROW(KoopmanAutoencoder<double>(a, 0), InvalidArgument);
  a.decoder = {};
  EXPECT_THROW(KoopmanAutoencoder<double>(a, 0), InvalidArgument);
  MatT<double> Y = MatT<double>::Zero(3, 11), U = MatT<double>::Zero(2, 10);
  EXPECT_THROW(TrajectoryWindows<double>(Y, U, {9}, 1), InvalidArgument);    // sizes
  EXPECT_THROW(TrajectoryWindows<double>(Y, U, {10}, 11), InvalidArgument);  // too short
  Y(1, 4) = std::nan("");
  EXPECT_THROW(TrajectoryWindows<double>(Y, U, {10}, 1), InvalidArgument);  // NaN
  EXPECT_THROW(parse_activation("sigmoid"), InvalidArgument);
}

TEST(DeepTrainer, DivergenceRestoresTheLastGoodEpoch) {
  KoopmanAutoencoder<double> model(tiny(Activation::Identity), 1);
  LossWeights w;
  Trainer<double> trainer(model, w, 1);
  auto d = data(3, 20, 1, 5);
  AdamState<double> adam;
  int done = 0;
  FitOptions opt;
  opt.epochs = 1;
  opt.batch_size = 8;
  trainer.fit(d, opt, adam, done, nullptr, nullptr);
  ASSERT_EQ(done, 1);
  const VecT<double> good = model.parameters();
  opt.epochs = 3;
  opt.adam.lr = 1e150;
  try {
    trainer.fit(d, opt, adam, done, nullptr, nullptr);
    FAIL() << "expected TrainingDiverged";
  } catch (const TrainingDiverged& e) {
    EXPECT_EQ(e.epoch(), 2);
    EXPECT_GE(e.batch(), 0);
  }
  EXPECT_EQ(done, 1);
  EXPECT_EQ(model.parameters(), good);
}

// Adam at lr 1e6 on a linear network grows the loss by many orders of magnitude and can stay
// finite; the growth check must catch it where the finiteness check does not.
TEST(DeepTrainer, LossGrowthBeyondTheFactorRaisesAndRestores) {
  auto d = data(3, 20, 1, 5);
  FitOptions opt;
  opt.epochs = 4;
  opt.batch_size = 8;
  opt.adam.lr = 1e6;
  {
    KoopmanAutoencoder<double> model(tiny(Activation::Identity), 1);
    Trainer<double> trainer(model, LossWeights{}, 1);
    AdamState<double> adam;
    int done = 0;
    const auto reports = trainer.fit(d, opt, adam, done, nullptr, nullptr);
    ASSERT_EQ(done, 4);  // no growth check: a "successful" run
    EXPECT_TRUE(std::isfinite(reports.back().train.total));
    EXPECT_GT(reports.back().train.total, 1e8);
  }
  KoopmanAutoencoder<double> model(tiny(Activation::Identity), 1);
  const VecT<double> initial = model.parameters();
  Trainer<double> trainer(model, LossWeights{}, 1);
  AdamState<double> adam;
  int done = 0;
  opt.divergence_factor = 1e4;
  try {
    trainer.fit(d, opt, adam, done, nullptr, nullptr);
    FAIL() << "expected TrainingDiverged";
  } catch (const TrainingDiverged& e) {
    EXPECT_EQ(e.epoch(), 1);
    EXPECT_GE(e.batch(), 1);
    EXPECT_NE(std::string(e.what()).find("exceeds divergence_factor"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(done, 0);
  EXPECT_EQ(model.parameters(), initial);
  opt.divergence_factor = 0.5;  // below 1 the first minibatch would count as divergence
  EXPECT_THROW(trainer.fit(d, opt, adam, done, nullptr, nullptr), InvalidArgument);
}

TEST(DeepTrainer, TrainingReducesTheLoss) {
  KoopmanAutoencoder<double> model(tiny(Activation::Elu), 2);
  LossWeights w;
  w.n_steps = 2;
  Trainer<double> trainer(model, w, 2);
  auto d = data(4, 40, 2, 9);
  const double before = trainer.evaluate(d).total;
  AdamState<double> adam;
  int done = 0;
  FitOptions opt;
  opt.epochs = 30;
  opt.batch_size = 16;
  opt.adam.lr = 1e-2;
  auto reports = trainer.fit(d, opt, adam, done, nullptr, nullptr);
  EXPECT_EQ(reports.size(), 30u);
  EXPECT_LT(trainer.evaluate(d).total, 0.2 * before);
}
