#include "models/recovery.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/status_matchers.h"

namespace tif {
namespace {

using ::tif::testing::StatusIs;

Eigen::VectorXd Msg(double x, double y, double vx, double vy) {
  Eigen::VectorXd m(4);
  m << x, y, vx, vy;
  return m;
}

TEST(RecoveryTest, NothingToRecoverFromWithoutHistory) {
  SenderHistory h;
  for (auto m : {RecoveryMethod::kHistoricalAverage, RecoveryMethod::kTrendExtrapolation,
                 RecoveryMethod::kHoldLast, RecoveryMethod::kMotionModel}) {
    EXPECT_FALSE(h.Recover(m, 3, SwarmMessageSchema()).has_value());
  }
}

TEST(RecoveryTest, HistoricalAverageOverTheWindow) {
  SenderHistory h(3);
  for (int t = 0; t < 5; ++t) h.AddTrusted(t, Msg(t, 2 * t, 1, 0));
  EXPECT_EQ(h.size(), 3u);  // bounded memory: steps 2, 3, 4
  const auto r = h.Recover(RecoveryMethod::kHistoricalAverage, 5, SwarmMessageSchema());
  ASSERT_TRUE(r.has_value());
  EXPECT_TRUE(r->isApprox(Msg(3, 6, 1, 0)));
}

TEST(RecoveryTest, TrendExtrapolationOneStepAndAcrossGaps) {
  SenderHistory h;
  h.AddTrusted(0, Msg(0, 0, 1, 0));
  EXPECT_EQ(*h.Recover(RecoveryMethod::kTrendExtrapolation, 1, SwarmMessageSchema()),
            Msg(0, 0, 1, 0));  // one trusted message: hold it
  h.AddTrusted(1, Msg(0.1, 0.2, 1, 2));
  EXPECT_TRUE(h.Recover(RecoveryMethod::kTrendExtrapolation, 2, SwarmMessageSchema())
                  ->isApprox(Msg(0.2, 0.4, 1, 4)));
  // Three steps after the last trusted one, the trend is followed for three steps.
  EXPECT_TRUE(h.Recover(RecoveryMethod::kTrendExtrapolation, 4, SwarmMessageSchema())
                  ->isApprox(Msg(0.4, 0.8, 1, 8)));
}

TEST(RecoveryTest, HoldLastAndMotionModel) {
  SenderHistory h;
  h.AddTrusted(10, Msg(1, 1, 2, -1));
  EXPECT_EQ(*h.Recover(RecoveryMethod::kHoldLast, 13, SwarmMessageSchema()), Msg(1, 1, 2, -1));
  // Three steps of 0.1 s at (2, -1) m/s.
  EXPECT_TRUE(h.Recover(RecoveryMethod::kMotionModel, 13, SwarmMessageSchema())
                  ->isApprox(Msg(1.6, 0.7, 2, -1)));
  h.Clear();
  EXPECT_TRUE(h.empty());
}

TEST(RecoveryTest, MethodNames) {
  EXPECT_EQ(*RecoveryMethodByName("historical_average"), RecoveryMethod::kHistoricalAverage);
  EXPECT_EQ(*RecoveryMethodByName("trend_extrapolation"), RecoveryMethod::kTrendExtrapolation);
  EXPECT_THAT(RecoveryMethodByName("kalman"), StatusIs(absl::StatusCode::kInvalidArgument));
}

}  // namespace
}  // namespace tif
