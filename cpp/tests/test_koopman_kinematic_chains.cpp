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
