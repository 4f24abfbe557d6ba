// Dense kernels of the deep Koopman autoencoder (detail/deep_kernels.hpp): the register-blocked GEMM of
// every ISA build against a plain triple loop, for all transposition cases, accumulate, strides
// and the edge shapes of the blocking (rows not a multiple of the strip height, columns not a
// multiple of the register block, k and m spanning several cache blocks).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "softkoop/common/isa.hpp"
#include "softkoop/detail/deep_kernels.hpp"

using namespace softkoop::koopman::deep;
using kernels::Index;

namespace {

template <class S>
std::vector<const kernels::Table<S>*> available_tables() {
  std::vector<const kernels::Table<S>*> t{&kernels::baseline_table<S>()};
  if (softkoop::common::cpu_runs(softkoop::common::Isa::Avx2))
    t.push_back(&kernels::avx2_table<S>());
  if (softkoop::common::cpu_runs(softkoop::common::Isa::Avx512))
    t.push_back(&kernels::avx512_table<S>());
  return t;
}

struct Shape {
  Index m, n, k;
};

// C = op(A) op(B) (+ C0) by the definition, in long double.
template <class S>
std::vector<long double> reference(bool ta, bool tb, const Shape& s, const std::vector<S>& A,
                                   Index lda, const std::vector<S>& B, Index ldb,
                                   const std::vector<S>& C0, Index ldc, bool accumulate) {
  std::vector<long double> C(static_cast<std::size_t>(s.m * s.n));
  for (Index j = 0; j < s.n; ++j)
    for (Index i = 0; i < s.m; ++i) {
      long double acc = accumulate ? C0[static_cast<std::size_t>(i + j * ldc)] : 0.0L;
      for (Index p = 0; p < s.k; ++p) {
        const S a = ta ? A[static_cast<std::size_t>(p + i * lda)]
                       : A[static_cast<std::size_t>(i + p * lda)];
        const S b = tb ? B[static_cast<std::size_t>(j + p * ldb)]
                       : B[static_cast<std::size_t>(p + j * ldb)];
        acc += static_cast<long double>(a) * static_cast<long double>(b);
      }
      C[static_cast<std::size_t>(i + j * s.m)] = acc;
    }
  return C;
}

template <class S>
void check_all_cases(double tol) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-1, 1);
  // Arm-network shapes, remainders in every dimension, one k > the k block (256) and one m
  // spanning several m blocks, and degenerate sizes.
  const std::vector<Shape> shapes{{72, 384, 72},  {18, 128, 72}, {72, 18, 256},
                                  {37, 53, 29},   {1, 1, 1},     {5, 3, 700},
                                  {530, 21, 300}, {48, 10, 128}, {7, 9, 0}};
  for (const auto* table : available_tables<S>()) {
    for (const Shape& s : shapes) {
      for (int c = 0; c < 4; ++c) {
        const bool ta = c & 1, tb = c & 2;
        for (bool accumulate : {false, true}) {
          // Leading dimensions larger than the matrices, to exercise strided access.
          const Index lda = (ta ? s.k : s.m) + 3, ldb = (tb ? s.n : s.k) + 2, ldc = s.m + 1;
          std::vector<S> A(static_cast<std::size_t>(lda * (ta ? s.m : s.k) + 1));
          std::vector<S> B(static_cast<std::size_t>(ldb * (tb ? s.k : s.n) + 1));
          std::vector<S> C(static_cast<std::size_t>(ldc * s.n + 1));
          for (auto& x : A) x = S(u(rng));
          for (auto& x : B) x = S(u(rng));
          for (auto& x : C) x = S(u(rng));
          const std::vector<S> C0 = C;
          table->gemm(ta, tb, s.m, s.n, s.k, A.data(), lda, B.data(), ldb, C.data(), ldc,
                      accumulate);
          const auto want = reference(ta, tb, s, A, lda, B, ldb, C0, ldc, accumulate);
          double worst = 0;
          for (Index j = 0; j < s.n; ++j)
            for (Index i = 0; i < s.m; ++i) {
              const long double d =
                  static_cast<long double>(C[static_cast<std::size_t>(i + j * ldc)]) -
                  want[static_cast<std::size_t>(i + j * s.m)];
              worst = std::max(worst, static_cast<double>(d < 0 ? -d : d));
            }
          // Relative to the size of the sum: |error| ≤ tol · (k + 1) per entry.
          EXPECT_LE(worst, tol * static_cast<double>(s.k + 1))
              << table->isa << " m=" << s.m << " n=" << s.n << " k=" << s.k << " ta=" << ta
              << " tb=" << tb << " accumulate=" << accumulate;
          // Padding between columns (ldc > m) and past the end is never written.
          for (Index j = 0; j < s.n; ++j)
            EXPECT_EQ(C[static_cast<std::size_t>(s.m + j * ldc)],
                      C0[static_cast<std::size_t>(s.m + j * ldc)]);
          EXPECT_EQ(C.back(), C0.back());
        }
      }
    }
  }
}

}  // namespace

TEST(DeepKernelsGemm, MatchesTheDefinitionDouble) { check_all_cases<double>(4e-16); }

TEST(DeepKernelsGemm, MatchesTheDefinitionFloat) { check_all_cases<float>(2.4e-7); }

TEST(DeepKernelsGemm, IsaBuildsAgreeOnTrainingShapes) {
  // The builds differ only in the order of the k-sum within a packet / FMA contraction: equal to
  // round-off on the arm network's layer shapes.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n01;
  const auto tables = available_tables<double>();
  for (const Shape s : {Shape{72, 384, 72}, Shape{72, 72, 384}, Shape{18, 384, 72}}) {
    std::vector<double> A(static_cast<std::size_t>(s.m * s.k)),
        B(static_cast<std::size_t>(s.k * s.n));
    for (auto& x : A) x = n01(rng);
    for (auto& x : B) x = n01(rng);
    std::vector<double> first;
    for (const auto* t : tables) {
      std::vector<double> C(static_cast<std::size_t>(s.m * s.n));
      t->gemm(false, false, s.m, s.n, s.k, A.data(), s.m, B.data(), s.k, C.data(), s.m, false);
      if (first.empty()) {
        first = C;
        continue;
      }
      for (std::size_t i = 0; i < C.size(); ++i) EXPECT_NEAR(C[i], first[i], 1e-12) << t->isa;
    }
  }
}

namespace {

// The fused layer kernels equal the unfused sequence (gemm, then the element-wise kernel).
template <class S>
void check_fused(double tol) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n01;
  for (const auto* t : available_tables<S>()) {
    for (const Shape s : {Shape{72, 384, 72}, Shape{18, 130, 72}, Shape{37, 21, 600}}) {
      for (Activation act :
           {Activation::Identity, Activation::Tanh, Activation::Elu, Activation::Relu}) {
        std::vector<S> W(static_cast<std::size_t>(s.m * s.k)),
            X(static_cast<std::size_t>(s.k * s.n)), b(static_cast<std::size_t>(s.m));
        for (auto& x : W) x = S(0.3 * n01(rng));
        for (auto& x : X) x = S(n01(rng));
        for (auto& x : b) x = S(n01(rng));
        // Forward: f(W X + b).
        std::vector<S> want(static_cast<std::size_t>(s.m * s.n)), got(want.size());
        t->gemm(false, false, s.m, s.n, s.k, W.data(), s.m, X.data(), s.k, want.data(), s.m, false);
        t->bias_activate(act, want.data(), s.m, s.n, b.data());
        t->dense_forward(act, s.m, s.n, s.k, W.data(), s.m, X.data(), s.k, b.data(), got.data(),
                         s.m);
        for (std::size_t i = 0; i < got.size(); ++i)
          ASSERT_NEAR(got[i], want[i], tol * (1 + std::abs(want[i])))
              << t->isa << " forward " << activation_name(act) << " entry " << i;
        // Input gradient: (Wᵀ G) ⊙ f'(·) given the activations `a` of the layer below; here
        // W is k × m (the layer maps m → k), G is k × n.
        std::vector<S> G(static_cast<std::size_t>(s.k * s.n)), a = want;
        for (auto& x : G) x = S(n01(rng));
        std::vector<S> Wt(static_cast<std::size_t>(s.k * s.m));
        for (auto& x : Wt) x = S(0.3 * n01(rng));
        std::vector<S> gw(static_cast<std::size_t>(s.m * s.n)), gg(gw.size());
        t->gemm(true, false, s.m, s.n, s.k, Wt.data(), s.k, G.data(), s.k, gw.data(), s.m, false);
        t->activation_backward(act, gw.data(), a.data(), static_cast<Index>(gw.size()));
        t->dense_input_grad(act, s.m, s.n, s.k, Wt.data(), s.k, G.data(), s.k, a.data(), s.m,
                            gg.data(), s.m);
        for (std::size_t i = 0; i < gg.size(); ++i)
          ASSERT_NEAR(gg[i], gw[i], tol * (1 + std::abs(gw[i])))
              << t->isa << " input grad " << activation_name(act) << " entry " << i;
      }
    }
  }
}

}  // namespace

TEST(DeepKernelsFused, EqualTheUnfusedSequenceDouble) { check_fused<double>(1e-14); }

TEST(DeepKernelsFused, EqualTheUnfusedSequenceFloat) { check_fused<float>(1e-6); }

TEST(DeepKernelsActivation, AccurateOverTheWholeRangeInEveryBuild) {
  // ELU and tanh against the C library over [−800, 800] (including the saturated ends and a
  // dense sampling around 0), in every ISA build: absolute error within a few ulps of 1.
  std::vector<double> x;
  for (double v = -800; v <= 800; v += 0.37) x.push_back(v);
  for (double v = -3; v <= 3; v += 1.0 / 1024) x.push_back(v);
  for (double v : {0.0, -0.0, 1e-300, -1e-300, 1e-9, -1e-9, 708.5, -708.5, 709.5, -745.5})
    x.push_back(v);
  const Index n = static_cast<Index>(x.size());
  const double zero_bias = 0;
  for (const auto* t : available_tables<double>()) {
    for (Activation act : {Activation::Elu, Activation::Tanh}) {
      std::vector<double> y = x;
      // One row per value (bias broadcast along columns) exercises the tail packets too.
      t->bias_activate(act, y.data(), 1, n, &zero_bias);
      double worst = 0;
      for (Index i = 0; i < n; ++i) {
        const double v = x[static_cast<std::size_t>(i)];
        const double want = act == Activation::Elu ? (v > 0 ? v : std::expm1(v)) : std::tanh(v);
        const double err =
            std::abs(y[static_cast<std::size_t>(i)] - want) / std::max(1.0, std::abs(want));
        worst = std::max(worst, err);
        if (act == Activation::Elu && v > 0) {
          EXPECT_EQ(y[static_cast<std::size_t>(i)], v);
        }
      }
      EXPECT_LE(worst, 4.5e-16) << t->isa << " " << activation_name(act);
    }
  }
}

TEST(DeepKernelsAdam, EveryBuildMatchesTheUpdateFormula) {
  // n = 37: whole packets and a scalar tail in every build.
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01;
  const Index n = 37;
  std::vector<double> theta0(n), g(n), m0(n), v0(n);
  for (Index i = 0; i < n; ++i) {
    theta0[static_cast<std::size_t>(i)] = n01(rng);
    g[static_cast<std::size_t>(i)] = n01(rng);
    m0[static_cast<std::size_t>(i)] = 0.1 * n01(rng);
    v0[static_cast<std::size_t>(i)] = std::abs(0.01 * n01(rng));
  }
  const double b1 = 0.9, b2 = 0.999, step = 1e-3 / (1 - 0.9 * 0.9),
               bc2 = std::sqrt(1 - 0.999 * 0.999), eps = 1e-8;
  for (const auto* t : available_tables<double>()) {
    auto theta = theta0, m = m0, v = v0;
    EXPECT_TRUE(
        t->adam_update(theta.data(), g.data(), m.data(), v.data(), n, b1, b2, step, bc2, eps))
        << t->isa;
    // The finiteness flag: one inf or NaN in a whole packet (entry 3) or in the tail (36).
    for (std::size_t bad : {std::size_t(3), std::size_t(36)}) {
      for (double x : {std::numeric_limits<double>::infinity(), std::nan("")}) {
        auto gb = g, tb = theta0, mb = m0, vb = v0;
        gb[bad] = x;
        EXPECT_FALSE(
            t->adam_update(tb.data(), gb.data(), mb.data(), vb.data(), n, b1, b2, step, bc2, eps))
            << t->isa << " entry " << bad << " = " << x;
      }
    }
    for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
      const double mi = m0[i] + (1 - b1) * (g[i] - m0[i]);
      const double vi = v0[i] * b2 + (1 - b2) * (g[i] * g[i]);
      const double ti = theta0[i] - step * mi / (std::sqrt(vi) / bc2 + eps);
      // Equal up to FMA contraction: a few ulps of the terms summed.
      EXPECT_NEAR(m[i], mi, 4e-16 * (std::abs(m0[i]) + std::abs(g[i]))) << t->isa;
      EXPECT_NEAR(v[i], vi, 4e-16 * (v0[i] + g[i] * g[i])) << t->isa;
      EXPECT_NEAR(theta[i], ti, 4e-16 * (std::abs(theta0[i]) + 1e-2)) << t->isa;
    }
  }
}

TEST(DeepKernelsRowSums, EveryBuildAddsTheRowSums) {
  // rows 72 (whole blocks), 37 (blocks, packets and a partial packet), 3; ld > rows.
  std::mt19937_64 rng(8);
  std::normal_distribution<double> n01;
  for (const auto* t : available_tables<double>()) {
    for (Index rows : {72, 37, 3}) {
      const Index cols = 29, ld = rows + 5;
      std::vector<double> G(static_cast<std::size_t>(ld * cols)),
          out(static_cast<std::size_t>(rows) + 1);
      for (auto& x : G) x = n01(rng);
      for (auto& x : out) x = n01(rng);
      const auto out0 = out;
      t->add_row_sums(G.data(), rows, cols, ld, out.data());
      for (Index i = 0; i < rows; ++i) {
        long double want = out0[static_cast<std::size_t>(i)];
        for (Index j = 0; j < cols; ++j) want += G[static_cast<std::size_t>(i + j * ld)];
        EXPECT_NEAR(out[static_cast<std::size_t>(i)], static_cast<double>(want), 1e-14)
            << t->isa << " rows " << rows;
      }
      EXPECT_EQ(out.back(), out0.back());  // nothing written past `rows`
    }
  }
}
