// Stability constraint of the deep Koopman trainer: projection of K onto the spectral-norm
// ball (spectral_projection.hpp, FitOptions::koopman_max_norm).

#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <random>

#include "softkoop/common/errors.hpp"
#include "softkoop/koopman/deep/spectral_projection.hpp"
#include "softkoop/koopman/deep/trainer.hpp"

using namespace softkoop::koopman::deep;

namespace {

Eigen::VectorXd singular_values(const Eigen::MatrixXd& A) {
  return Eigen::JacobiSVD<Eigen::MatrixXd>(A).singularValues();
}

Eigen::MatrixXd random_matrix(Index n, double scale, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  Eigen::MatrixXd A(n, n);
  for (Index i = 0; i < A.size(); ++i) A.data()[i] = scale * g(rng);
  return A;
}

}  // namespace

TEST(DeepStability, ProjectionClipsOnlyTheLargeSingularValues) {
  Eigen::MatrixXd A = random_matrix(12, 0.5, 3);
  const Eigen::VectorXd before = singular_values(A);
  ASSERT_GT(before[0], 1.0);
  ASSERT_LT(before[before.size() - 1], 0.9);
  Eigen::MatrixXd P = A;
  const double norm = project_spectral_norm<double>(P.data(), 12, 0.9);
  EXPECT_NEAR(norm, before[0], 1e-12);
  const Eigen::VectorXd after = singular_values(P);
  for (Index i = 0; i < after.size(); ++i)
    EXPECT_NEAR(after[i], std::min(before[i], 0.9), 1e-12) << i;
  // The Frobenius-nearest matrix of norm <= 0.9: its distance is the clipped part only.
  double clipped = 0;
  for (Index i = 0; i < before.size(); ++i) clipped += std::pow(std::max(before[i] - 0.9, 0.0), 2);
  EXPECT_NEAR((P - A).squaredNorm(), clipped, 1e-10);
}

TEST(DeepStability, ProjectionLeavesAFeasibleMatrixAlone) {
  Eigen::MatrixXd A = random_matrix(8, 0.05, 4);
  Eigen::MatrixXd P = A;
  project_spectral_norm<double>(P.data(), 8, 1.0);
  EXPECT_EQ((P - A).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_THROW(project_spectral_norm<double>(P.data(), 8, 0.0), softkoop::InvalidArgument);
}

TEST(DeepStability, LargeMatricesUseTheSameProjection) {
  // N > 64 takes the divide-and-conquer SVD: same clipped spectrum.
  Eigen::MatrixXd A = random_matrix(80, 0.2, 6);
  const Eigen::VectorXd before = singular_values(A);
  ASSERT_GT(before[0], 1.0);
  project_spectral_norm<double>(A.data(), 80, 1.0);
  const Eigen::VectorXd after = singular_values(A);
  for (Index i = 0; i < after.size(); ++i)
    EXPECT_NEAR(after[i], std::min(before[i], 1.0), 1e-10) << i;
}

TEST(DeepStability, FloatProjectionStaysUnderTheBound) {
  Eigen::MatrixXf A = random_matrix(20, 1.0, 5).cast<float>();
  project_spectral_norm<float>(A.data(), 20, 0.99);
  EXPECT_LE(singular_values(A.cast<double>())[0], 0.99);
}

TEST(DeepStability, TrainingKeepsTheKoopmanNormBounded) {
  Architecture a;
  a.n_outputs = 3;
  a.n_inputs = 2;
  a.encoder = {6, 4};
  a.decoder = {4, 6};
  KoopmanAutoencoder<double> model(a, 1);
  LossWeights w;
  w.n_steps = 3;
  Trainer<double> trainer(model, w, 1);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1, 1);
  // A growing signal: unconstrained training pushes ‖K‖₂ above 1.
  MatT<double> Y(3, 2 * 41), U(2, 2 * 40);
  for (Index j = 0; j < Y.cols(); ++j)
    for (Index i = 0; i < 3; ++i) Y(i, j) = 0.02 * std::exp(0.04 * (j % 41)) * (i + 1);
  for (Index j = 0; j < U.cols(); ++j)
    for (Index i = 0; i < 2; ++i) U(i, j) = 0.01 * u(rng);
  TrajectoryWindows<double> d(Y, U, {40, 40}, 3);
  FitOptions opt;
  opt.epochs = 40;
  opt.batch_size = 16;
  opt.adam.lr = 1e-2;
  opt.koopman_max_norm = 0.95;
  AdamState<double> adam;
  int done = 0;
  trainer.fit(d, opt, adam, done, nullptr, nullptr);
  EXPECT_LE(singular_values(Eigen::MatrixXd(model.koopman_matrix()))[0], 0.95 + 1e-12);
  opt.koopman_max_norm = -1;
  EXPECT_THROW(trainer.fit(d, opt, adam, done, nullptr, nullptr), softkoop::InvalidArgument);
}
