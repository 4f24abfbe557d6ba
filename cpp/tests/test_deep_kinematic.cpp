// Forward kinematics of tracking-point chains and the kinematic decoder head: the reverse pass
// against central differences of the forward map, the map against a hand-built planar chain,
// and the arguments.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <memory>
#include <random>

#include "softkoop/common/errors.hpp"
#include "softkoop/koopman/deep/kinematic_decoder.hpp"

using namespace softkoop::koopman::deep;
using Index = Eigen::Index;

namespace {

// A clamped chain 0-1-2-3 and a free-based chain 4-5 (base frame rotated about x), point 6 loose.
std::shared_ptr<ForwardKinematics> two_chains() {
  Eigen::Matrix3d F2 = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return std::make_shared<ForwardKinematics>(
      7, std::vector<std::vector<Index>>{{0, 1, 2, 3}, {4, 5}},
      std::vector<Eigen::Matrix3d>{Eigen::Matrix3d::Identity(), F2},
      std::vector<std::optional<Eigen::Vector3d>>{Eigen::Vector3d(0.1, 0, 0), std::nullopt});
}

}  // namespace

TEST(ForwardKinematics, PlanarChainIsTheSumOfRotatedSegments) {
  auto fk = two_chains();
  ASSERT_EQ(fk->n_coordinates(), 9 + 3 + 3 + 3);
  Eigen::VectorXd q = Eigen::VectorXd::Zero(fk->n_coordinates()), y(fk->n_outputs());
  // Chain 0 bends about x by 0.3 rad per joint (ω = (0.3, 0, 0)), segments of 0.2 m.
  for (int i = 0; i < 3; ++i) {
    q[3 * i] = 0.3;
    q[3 * i + 2] = 0.2;
  }
  fk->forward(q.data(), q.size(), 1, y.data(), y.size());
  Eigen::Vector3d p(0.1, 0, 0);
  for (int i = 0; i < 3; ++i) {
    const double a = 0.3 * (i + 1);  // rotation about x turns e3 into (0, -sin a, cos a)
    p += 0.2 * Eigen::Vector3d(0, -std::sin(a), std::cos(a));
    EXPECT_LE((y.segment(3 * (i + 1), 3) - p).norm(), 1e-14);
  }
}

TEST(ForwardKinematics, ReversePassMatchesCentralDifferences) {
  auto fk = two_chains();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.7, 0.7);
  const Index nq = fk->n_coordinates(), ny = fk->n_outputs(), n = 3;
  Eigen::MatrixXd Q(nq, n), G(ny, n), dQ(nq, n);
  for (Index i = 0; i < Q.size(); ++i) Q.data()[i] = u(rng);
  Q(0, 0) = Q(1, 0) = 1e-6;  // the small-angle series
  for (Index i = 0; i < G.size(); ++i) G.data()[i] = u(rng);
  fk->backward(Q.data(), nq, n, G.data(), ny, dQ.data(), nq);
  const double h = 1e-6;
  Eigen::VectorXd yp(ny), ym(ny);
  for (Index s = 0; s < n; ++s)
    for (Index k = 0; k < nq; ++k) {
      Eigen::VectorXd qp = Q.col(s), qm = Q.col(s);
      qp[k] += h;
      qm[k] -= h;
      fk->forward(qp.data(), nq, 1, yp.data(), ny);
      fk->forward(qm.data(), nq, 1, ym.data(), ny);
      const double fd = G.col(s).dot(yp - ym) / (2 * h);
      EXPECT_NEAR(dQ(k, s), fd, 1e-7 * std::max(1.0, std::abs(fd))) << "sample " << s << " q " << k;
    }
}

TEST(KinematicDecoder, ScalesAndChecksItsArguments) {
  auto fk = two_chains();
  const Index nq = fk->n_coordinates(), ny = fk->n_outputs();
  Eigen::VectorXd yc = Eigen::VectorXd::Constant(ny, 0.1), yh = Eigen::VectorXd::Constant(ny, 2);
  Eigen::VectorXd qc = Eigen::VectorXd::Constant(nq, 0.2), qh = Eigen::VectorXd::Constant(nq, 0.5);
  KinematicDecoder head(fk, 1, true, yc, yh, qc, qh);
  EXPECT_EQ(head.input_rows(), nq + ny);
  Eigen::MatrixXd raw = Eigen::MatrixXd::Random(nq + ny, 2), Q, Y;
  head.forward(raw, Q, Y);
  Eigen::MatrixXd q = (raw.topRows(nq).array() * 0.5 + 0.2).matrix(), y(ny, 2);
  fk->forward(q.data(), nq, 2, y.data(), ny);
  EXPECT_LE((Y - ((y.array() - 0.1) / 2).matrix() - raw.bottomRows(ny)).norm(), 1e-14);
  EXPECT_THROW(KinematicDecoder(fk, 1, false, yc, -yh, qc, qh), softkoop::InvalidArgument);
  EXPECT_THROW(KinematicDecoder(fk, 2, false, yc, yh, qc, qh), softkoop::InvalidArgument);
  EXPECT_THROW(ForwardKinematics(3, {{0, 1, 1}}, {Eigen::Matrix3d::Identity()}, {std::nullopt}),
               softkoop::InvalidArgument);
}
