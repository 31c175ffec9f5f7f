#include "sim/formation.h"

#include <cmath>
#include <numbers>

#include "gtest/gtest.h"

namespace tif::sim {
namespace {

TEST(FormationTest, LeaderAtTipWingsAlternateLeftFirst) {
  const double a = 35.0 * std::numbers::pi / 180;
  const auto o = VFormationOffsets(5, 2.0, a);
  ASSERT_EQ(o.size(), 5u);
  EXPECT_EQ(o[0], Eigen::Vector2d(0, 0));
  EXPECT_NEAR(o[1].x(), -2 * std::cos(a), 1e-12);
  EXPECT_NEAR(o[1].y(), 2 * std::sin(a), 1e-12);
  EXPECT_NEAR(o[2].y(), -2 * std::sin(a), 1e-12);
  EXPECT_NEAR(o[3].x(), -4 * std::cos(a), 1e-12);
  EXPECT_GT(o[3].y(), 0);
  EXPECT_LT(o[4].y(), 0);
}

TEST(FormationTest, SlotsAreDistinctAndAtLeastASpacingApartForEverySwarmSize) {
  const double a = 35.0 * std::numbers::pi / 180;
  for (int n = 2; n <= 64; ++n) {
    const auto o = VFormationOffsets(n, 2.0, a);
    ASSERT_EQ(static_cast<int>(o.size()), n);
    double closest = 1e9;
    for (int i = 0; i < n; ++i) {
      EXPECT_LE(o[i].x(), 0.0) << "slot " << i << " ahead of the leader, n=" << n;
      for (int j = i + 1; j < n; ++j) closest = std::min(closest, (o[i] - o[j]).norm());
    }
    EXPECT_GE(closest, 2.0 - 1e-9) << "n=" << n;
    // Symmetric wings: the left and right slots of each rank mirror each other.
    for (int k = 1; k + 1 < n; k += 2) {
      EXPECT_NEAR(o[k].x(), o[k + 1].x(), 1e-12);
      EXPECT_NEAR(o[k].y(), -o[k + 1].y(), 1e-12);
    }
  }
}

TEST(FormationTest, WorldRotationFollowsHeading) {
  const Eigen::Vector2d north(0, 1);
  const Eigen::Vector2d behind_left = FormationToWorld({-1, 1}, north);
  EXPECT_NEAR(behind_left.x(), -1, 1e-12);  // left of a northbound leader is west
  EXPECT_NEAR(behind_left.y(), -1, 1e-12);  // behind is south
}

}  // namespace
}  // namespace tif::sim
