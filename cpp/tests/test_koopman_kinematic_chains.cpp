// Kinematic encoding in the core: a hand-computed chain, free bases and loose points in the
// layout, and the errors of degenerate segments.
#include <gtest/gtest.h>

#include <cmath>

#include "softkoop/common/errors.hpp"
#include "softkoop/koopman/kinematic_chains.hpp"

using namespace softkoop;
using softkoop::koopman::KinematicChains;

TEST(KinematicChains, TiltedSegmentIsItsMinimalRotation) {
  // 4 points up e3; the second segment tilted by 0.3 rad towards +x: ω = (0, 0.3), and the
  // later segments are straight relative to it.
  KinematicChains k(4, {{0, 1, 2, 3}}, {Mat3::Identity()}, {false});
  ASSERT_EQ(k.n_coordinates(), 9);
  RowMatX Y(1, 12);
  const Vec3 t(std::sin(0.3), 0.0, std::cos(0.3));
  Vec3 p1(0, 0, 0.2), p2 = p1 + 0.2 * t, p3 = p2 + 0.2 * t;
  Y << 0, 0, 0, p1.transpose(), p2.transpose(), p3.transpose();
  RowMatX Q(1, 9);
  k.encode(Y, Q);
  const double want[9] = {0, 0, 0.2, 0, 0.3, 0.2, 0, 0, 0.2};
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(Q(0, i), want[i], 1e-15) << i;
}

TEST(KinematicChains, FreeBasesAndLoosePointsKeepTheirPositions) {
  KinematicChains k(4, {{1, 2}}, {Mat3::Identity()}, {true});
  ASSERT_EQ(k.n_coordinates(), 3 + 3 + 6);
  RowMatX Y(1, 12);
  Y << 1, 2, 3, 0.5, 0, 0, 0.5, 0, 0.1, 7, 8, 9;
  RowMatX Q(1, 12);
  k.encode(Y, Q);
  EXPECT_DOUBLE_EQ(Q(0, 0), 0.5);    // the free base
  EXPECT_NEAR(Q(0, 5), 0.1, 1e-15);  // the segment's length
  EXPECT_DOUBLE_EQ(Q(0, 6), 1);      // loose points 0 and 3
  EXPECT_DOUBLE_EQ(Q(0, 11), 9);
}

TEST(KinematicChains, DecodingInvertsTheEncoding) {
  // A bent chain from a fixed base at (1, 2, 3), a free-base chain and a loose point.
  KinematicChains k(7, {{0, 1, 2, 3}, {4, 5}}, {Mat3::Identity(), Mat3::Identity()}, {false, true});
  ASSERT_EQ(k.n_coordinates(), 9 + 3 + 3 + 3);
  RowMatX Q(2, 18);
  Q << 0, 0, 0.2, 0.1, 0.3, 0.2, -0.4, 0.2, 0.1, 5, 6, 7, 0.2, -0.1, 0.3, 7, 8, 9,  //
      1e-9, 0, 0.3, 0, 0, 0.3, 2.0, 1.0, 0.2, 0, 0, 0, 0.5, 0.5, 0.1, -1, -2, -3;
  RowMatX base(2, 3);
  base << 1, 2, 3, 99, 99, 99;  // the second row (a free base) is not read
  RowMatX Y(2, 21);
  k.decode(Q, base, Y);
  EXPECT_DOUBLE_EQ(Y(0, 0), 1);      // the fixed base
  EXPECT_DOUBLE_EQ(Y(0, 12), 5);     // the free base
  EXPECT_DOUBLE_EQ(Y(1, 20), -3);    // the loose point
  EXPECT_NEAR(Y(0, 5), 3.2, 1e-15);  // the first segment along the base's d3
  RowMatX Q2(2, 18);
  k.encode(Y, Q2);
  EXPECT_LT((Q2 - Q).cwiseAbs().maxCoeff(), 1e-13);
  RowMatX wrong(2, 20);
  EXPECT_THROW(k.decode(Q, base, wrong), InvalidArgument);
  EXPECT_THROW(k.decode(Q, RowMatX(1, 3), Y), InvalidArgument);
}

TEST(KinematicChains, DegenerateSegmentsAndBadLayoutsThrow) {
  KinematicChains k(3, {{0, 1, 2}}, {Mat3::Identity()}, {false});
  RowMatX Q(1, 6);
  RowMatX same = RowMatX::Zero(1, 9);
  EXPECT_THROW(k.encode(same, Q), InvalidArgument);
  RowMatX folded(1, 9);
  folded << 0, 0, 0, 0, 0, 0.2, 0, 0, 0.1;  // straight back down
  EXPECT_THROW(k.encode(folded, Q), InvalidArgument);
  EXPECT_THROW(KinematicChains(3, {{0}}, {Mat3::Identity()}, {false}), InvalidArgument);
  EXPECT_THROW(KinematicChains(3, {{0, 1, 2}}, {2.0 * Mat3::Identity()}, {false}), InvalidArgument);
}
