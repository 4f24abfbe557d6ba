#pragma once
// Helpers shared by the deep Koopman GoogleTests: every window id of a data set, and the
// central-difference check of a trainer's analytic gradient (float64).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "softkoop/koopman/deep/trainer.hpp"

namespace softkoop::koopman::deep::test {

// n_traj trajectories of T steps, 3 smooth outputs and 2 random inputs, stacked column-wise.
inline TrajectoryWindows<double> sine_data(int n_traj, Index T, int S, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  MatT<double> Y(3, n_traj * (T + 1)), U(2, n_traj * T);
  for (Index j = 0; j < Y.cols(); ++j)
    for (Index i = 0; i < 3; ++i) Y(i, j) = std::sin(0.3 * j + i) + 0.1 * u(rng);
  for (Index j = 0; j < U.cols(); ++j)
    for (Index i = 0; i < 2; ++i) U(i, j) = u(rng);
  return TrajectoryWindows<double>(Y, U, std::vector<Index>(n_traj, T), S);
}

inline std::vector<Index> all_ids(const TrajectoryWindows<double>& d) {
  std::vector<Index> ids(static_cast<std::size_t>(d.size()));
  for (Index i = 0; i < d.size(); ++i) ids[static_cast<std::size_t>(i)] = i;
  return ids;
}

// Every parameter's gradient against (L(p + h) − L(p − h)) / 2h, to 1e-6 relative (the
// absolute floor 1e-9 keeps parameters with a vanishing gradient from failing on round-off).
inline void expect_gradient_matches_central_differences(KoopmanAutoencoder<double>& model,
                                                        Trainer<double>& trainer,
                                                        const TrajectoryWindows<double>& d,
                                                        double h = 1e-5) {
  const auto ids = all_ids(d);
  VecT<double> g;
  trainer.loss_and_grad(d, ids.data(), d.size(), &g);
  ASSERT_EQ(g.size(), model.n_parameters());
  for (Index i = 0; i < model.n_parameters(); ++i) {
    const double p0 = model.parameters()[i];
    model.parameters()[i] = p0 + h;
    const double lp = trainer.loss_and_grad(d, ids.data(), d.size(), nullptr).total;
    model.parameters()[i] = p0 - h;
    const double lm = trainer.loss_and_grad(d, ids.data(), d.size(), nullptr).total;
    model.parameters()[i] = p0;
    const double fd = (lp - lm) / (2 * h);
    EXPECT_NEAR(g[i], fd, 1e-6 * std::max(std::abs(fd), 1e-3)) << "parameter " << i;
  }
}

}  // namespace softkoop::koopman::deep::test
