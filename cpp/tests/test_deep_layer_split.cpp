// Layer split of the deep Koopman trainer (layer_kernels.hpp, trainer.hpp): every split kernel
// equals the unsplit call bitwise (row and column blocks, the gemm in-place/packed boundary,
// tails that are not whole packets), and a trainer with two threads and the layer split gives
// bitwise the loss, gradient and trained parameters of one thread, for the plain and the
// state-inclusive network, float64 and float32.
#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <vector>

#include "softkoop/koopman/deep/layer_kernels.hpp"
#include "softkoop/koopman/deep/trainer.hpp"

using namespace softkoop::koopman::deep;

namespace {

template <class S>
std::vector<S> random_vector(Index n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<S> v(static_cast<std::size_t>(n));
  for (auto& x : v) x = S(u(rng));
  return v;
}

template <class S>
bool bitwise_equal(const std::vector<S>& a, const std::vector<S>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(S)) == 0;
}

// Every transposition case and the element-wise kernels on shapes where the split takes rows
// (m >= n), columns (m < n), and where halving m would flip gemm's in-place decision (float:
// m = 160, k = 600 packs, m = 80 would be read in place), with row counts that are not whole
// packets (37, 1000 + 3).
template <class S>
void check_split_kernels() {
  const auto& table = kernels::table<S>();
  WorkerPool pool(2);
  const LayerKernels<S> split(table, &pool);
  ASSERT_EQ(split.threads(), 2);
  struct Shape {
    Index m, n, k;
  };
  for (const Shape sh : {Shape{160, 96, 600}, Shape{1003, 64, 200}, Shape{37, 900, 120},
                         Shape{256, 256, 256}, Shape{96, 48, 800}}) {
    for (int tcase = 0; tcase < 4; ++tcase) {
      const bool ta = tcase & 1, tb = tcase & 2;
      const Index lda = ta ? sh.k : sh.m, ldb = tb ? sh.n : sh.k;
      const auto A = random_vector<S>(sh.m * sh.k, 1), B = random_vector<S>(sh.k * sh.n, 2);
      for (bool acc : {false, true}) {
        auto C1 = random_vector<S>(sh.m * sh.n, 3), C2 = C1;
        table.gemm(ta, tb, sh.m, sh.n, sh.k, A.data(), lda, B.data(), ldb, C1.data(), sh.m, acc);
        split.gemm(ta, tb, sh.m, sh.n, sh.k, A.data(), lda, B.data(), ldb, C2.data(), sh.m, acc);
        EXPECT_TRUE(bitwise_equal(C1, C2)) << "gemm " << sh.m << "x" << sh.n << "x" << sh.k
                                           << " ta " << ta << " tb " << tb << " acc " << acc;
      }
    }
    const auto W = random_vector<S>(sh.m * sh.k, 4), X = random_vector<S>(sh.k * sh.n, 5);
    const auto bias = random_vector<S>(sh.m, 6);
    for (Activation act : {Activation::Elu, Activation::Tanh, Activation::Identity}) {
      std::vector<S> o1(static_cast<std::size_t>(sh.m * sh.n)), o2 = o1;
      table.dense_forward(act, sh.m, sh.n, sh.k, W.data(), sh.m, X.data(), sh.k, bias.data(),
                          o1.data(), sh.m);
      split.dense_forward(act, sh.m, sh.n, sh.k, W.data(), sh.m, X.data(), sh.k, bias.data(),
                          o2.data(), sh.m);
      EXPECT_TRUE(bitwise_equal(o1, o2)) << "dense_forward " << sh.m << "x" << sh.n;
      // Input gradient of a layer with k outputs and m inputs: W (k × m), G (k × n), a (m × n).
      const auto G = random_vector<S>(sh.k * sh.n, 7), a = random_vector<S>(sh.m * sh.n, 8);
      std::vector<S> g1(static_cast<std::size_t>(sh.m * sh.n)), g2 = g1;
      table.dense_input_grad(act, sh.m, sh.n, sh.k, W.data(), sh.k, G.data(), sh.k, a.data(), sh.m,
                             g1.data(), sh.m);
      split.dense_input_grad(act, sh.m, sh.n, sh.k, W.data(), sh.k, G.data(), sh.k, a.data(), sh.m,
                             g2.data(), sh.m);
      EXPECT_TRUE(bitwise_equal(g1, g2)) << "dense_input_grad " << sh.m << "x" << sh.n;
      auto d1 = random_vector<S>(sh.m * sh.n, 9), d2 = d1;
      table.activation_backward(act, d1.data(), a.data(), sh.m * sh.n);
      split.activation_backward(act, d2.data(), a.data(), sh.m * sh.n);
      EXPECT_TRUE(bitwise_equal(d1, d2)) << "activation_backward";
    }
    const auto Gr = random_vector<S>(sh.m * sh.n, 11);
    auto r1 = random_vector<S>(sh.m, 10), r2 = r1;
    table.add_row_sums(Gr.data(), sh.m, sh.n, sh.m, r1.data());
    split.add_row_sums(Gr.data(), sh.m, sh.n, sh.m, r2.data());
    EXPECT_TRUE(bitwise_equal(r1, r2)) << "add_row_sums " << sh.m << "x" << sh.n;
  }
}

// for_ranges covers [0, n) exactly once with aligned inner boundaries.
TEST(DeepLayerKernels, RangesCoverEveryEntryOnce) {
  WorkerPool pool(2);
  const LayerKernels<double> split(kernels::table<double>(), &pool);
  for (Index n : {Index(0), Index(1), Index(31), Index(33), Index(1000), Index(1 << 16)}) {
    std::vector<int> hits(static_cast<std::size_t>(n), 0);
    split.for_ranges(n, 0, [&](int part, Index i0, Index i1) {
      EXPECT_TRUE(part == 0 || part == 1);
      if (i0 > 0) {
        EXPECT_EQ(i0 % split.align(), 0);
      }
      for (Index i = i0; i < i1; ++i) ++hits[static_cast<std::size_t>(i)];
    });
    for (int h : hits) ASSERT_EQ(h, 1) << "n = " << n;
  }
}

TEST(DeepLayerKernels, SplitCallsEqualTheUnsplitOnesDouble) { check_split_kernels<double>(); }
TEST(DeepLayerKernels, SplitCallsEqualTheUnsplitOnesFloat) { check_split_kernels<float>(); }

// A network wide enough that every product is split (widths 160–200, batch 48, S = 2), with
// an odd number of outputs so row tails are partial packets.
Architecture wide(bool inclusive) {
  Architecture a;
  a.n_outputs = 37;
  a.n_inputs = 5;
  a.encoder = {200, 176, 96};
  a.decoder = {96, 176, 200};
  a.activation = Activation::Elu;
  if (inclusive) {
    a.state_inclusive = true;
    a.n_decoded = 21;
  }
  return a;
}

template <class S>
TrajectoryWindows<S> wide_data(int S_steps) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  const int n_traj = 3;
  const Index T = 40;
  MatT<S> Y(37, n_traj * (T + 1)), U(5, n_traj * T);
  for (Index i = 0; i < Y.size(); ++i) Y.data()[i] = S(u(rng));
  for (Index i = 0; i < U.size(); ++i) U.data()[i] = S(u(rng));
  return TrajectoryWindows<S>(Y, U, std::vector<Index>(n_traj, T), S_steps);
}

template <class S>
void check_trainer_matches_one_thread(bool inclusive) {
  LossWeights w;
  w.n_steps = 2;
  w.weight_decay = 1e-3;
  const auto data = wide_data<S>(w.n_steps);
  KoopmanAutoencoder<S> m1(wide(inclusive), 3), m2(wide(inclusive), 3);
  Trainer<S> t1(m1, w, 1), t2(m2, w, 2, ThreadSplit::Layers);
  ASSERT_EQ(t2.thread_split(), ThreadSplit::Layers);
  ASSERT_EQ(t2.threads(), 2);
  std::vector<Index> ids(static_cast<std::size_t>(data.size()));
  for (Index i = 0; i < data.size(); ++i) ids[static_cast<std::size_t>(i)] = (i * 7) % data.size();
  VecT<S> g1, g2;
  const LossParts l1 = t1.loss_and_grad(data, ids.data(), 48, &g1);
  const LossParts l2 = t2.loss_and_grad(data, ids.data(), 48, &g2);
  EXPECT_EQ(l1.total, l2.total);
  ASSERT_EQ(g1.size(), g2.size());
  EXPECT_EQ(std::memcmp(g1.data(), g2.data(), sizeof(S) * static_cast<std::size_t>(g1.size())), 0);
  // Three epochs of minibatch Adam (a short last batch each) with a mask: equal parameters.
  FitOptions opt;
  opt.epochs = 3;
  opt.batch_size = 48;
  opt.adam.lr = 1e-3;
  opt.gradient_mask.assign(static_cast<std::size_t>(m1.n_parameters()), 1.0);
  for (std::size_t i = 0; i < opt.gradient_mask.size(); i += 5) opt.gradient_mask[i] = 0.0;
  AdamState<S> a1, a2;
  int e1 = 0, e2 = 0;
  t1.fit(data, opt, a1, e1, nullptr, nullptr);
  t2.fit(data, opt, a2, e2, nullptr, nullptr);
  EXPECT_EQ(e2, 3);
  const auto& p1 = m1.parameters();
  const auto& p2 = m2.parameters();
  EXPECT_EQ(std::memcmp(p1.data(), p2.data(), sizeof(S) * static_cast<std::size_t>(p1.size())), 0);
  EXPECT_EQ(std::memcmp(a2.v.data(), a1.v.data(), sizeof(S) * static_cast<std::size_t>(p1.size())),
            0);
  EXPECT_NE((p1 - KoopmanAutoencoder<S>(wide(inclusive), 3).parameters()).cwiseAbs().maxCoeff(),
            S(0));
}

}  // namespace

TEST(DeepLayerSplit, TrainerEqualsOneThreadDouble) {
  check_trainer_matches_one_thread<double>(false);
}
TEST(DeepLayerSplit, TrainerEqualsOneThreadFloat) {
  check_trainer_matches_one_thread<float>(false);
}
TEST(DeepLayerSplit, StateInclusiveTrainerEqualsOneThread) {
  check_trainer_matches_one_thread<double>(true);
}

TEST(DeepLayerSplit, AutomaticChoosesBySize) {
  LossWeights w;
  KoopmanAutoencoder<double> small(wide(false), 1);
  EXPECT_EQ(Trainer<double>(small, w, 2).thread_split(), ThreadSplit::Batch);
  EXPECT_EQ(Trainer<double>(small, w, 1, ThreadSplit::Layers).thread_split(), ThreadSplit::Batch);
  Architecture big = wide(false);
  big.encoder = {kLayerSplitWidth, 96};
  KoopmanAutoencoder<double> large(big, 1);
  EXPECT_EQ(Trainer<double>(large, w, 2).thread_split(), ThreadSplit::Layers);
  EXPECT_EQ(Trainer<double>(large, w, 2, ThreadSplit::Batch).thread_split(), ThreadSplit::Batch);
}
