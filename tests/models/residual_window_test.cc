#include "models/residual_window.h"

#include <array>
#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace tif {
namespace {

TEST(ResidualWindowTest, TheLevelIsTheUpperDecileOfTheDistancesWithinTheCap) {
  ResidualWindow window;
  for (int d = 1; d <= 10; ++d) window.Add(d);
  // Ten distances within the cap: of the ranks 0..9, rank round(0.9 * 9) = 8, the distance 9.
  ASSERT_TRUE(window.Level(100).has_value());
  EXPECT_DOUBLE_EQ(*window.Level(100), std::log(9.0));
  // Only 1..5 within a cap of 5: rank round(0.9 * 4) = 4, the distance 5.
  EXPECT_DOUBLE_EQ(*window.Level(5), std::log(5.0));
}

TEST(ResidualWindowTest, DistancesBeyondANarrowCapCountOnceTheCapWidens) {
  ResidualWindow window;
  for (int i = 0; i < 20; ++i) window.Add(i % 2 == 0 ? 1.0 : 50.0);
  // At a cap of 10 the large half is left out, as gross outliers are...
  EXPECT_DOUBLE_EQ(*window.Level(10), 0.0);
  // ...and counts as soon as the cap covers it: nothing was thrown away when it arrived.
  EXPECT_DOUBLE_EQ(*window.Level(100), std::log(50.0));
}

TEST(ResidualWindowTest, NoLevelUntilEnoughDistancesAreWithinTheCap) {
  ResidualWindow window;
  for (int i = 0; i < ResidualWindow::kReady - 1; ++i) window.Add(1);
  EXPECT_FALSE(window.Level(10).has_value());
  window.Add(1000);  // beyond the cap: not one of the kReady
  EXPECT_FALSE(window.Level(10).has_value());
  window.Add(2);
  EXPECT_TRUE(window.Level(10).has_value());
  window.Add(std::nan(""));  // no distance at all
  window.Clear();
  EXPECT_FALSE(window.Level(10).has_value());
}

TEST(ResidualWindowTest, KeepsTheLastWindowOfDistancesInBothOrders) {
  ResidualWindow window;
  // A window full of large distances, then a full window of small ones: the large ones have
  // all left, whichever order they are sorted in.
  for (int i = 0; i < ResidualWindow::kWindow; ++i) window.Add(100 + i);
  for (int i = 0; i < ResidualWindow::kWindow; ++i) window.Add(1 + 0.01 * (i % 7));
  EXPECT_LT(*window.Level(1e9), std::log(1.1));
  // One more large distance is one of kWindow: it stays above the upper decile.
  window.Add(500);
  EXPECT_LT(*window.Level(1e9), std::log(1.1));
}

TEST(ResidualWindowTest, AYoungWindowHasAYoungLevelUntilItIsReady) {
  ResidualWindow window;
  EXPECT_FALSE(window.YoungLevel(10).has_value());  // empty
  window.Add(3);
  window.Add(1000);  // beyond the cap: not counted
  auto young = window.YoungLevel(10);
  ASSERT_TRUE(young.has_value());
  EXPECT_EQ(young->distances, 1);
  EXPECT_DOUBLE_EQ(young->level, std::log(3.0));
  for (int i = 1; i < ResidualWindow::kReady - 1; ++i) window.Add(2);
  young = window.YoungLevel(10);
  ASSERT_TRUE(young.has_value());
  EXPECT_EQ(young->distances, ResidualWindow::kReady - 1);
  // Ready: the ready level, and no young one.
  window.Add(2);
  EXPECT_TRUE(window.Level(10).has_value());
  EXPECT_FALSE(window.YoungLevel(10).has_value());
  // The wider cap counts the large distance: still ready.
  EXPECT_FALSE(window.YoungLevel(1e6).has_value());
}

// Calibration statistics: the ready ones about 0, those of k young distances lower by
// 0.3 * (kSizes + 1 - k) and more spread, as the upper decile of fewer distances is.
struct YoungCalibration {
  std::vector<double> ready;
  std::array<std::vector<double>, YoungConditionLevels::kSizes> young;
};

YoungCalibration SyntheticYoungCalibration(size_t per_size, size_t of_one_distance = 0) {
  YoungCalibration c;
  for (int i = 0; i < 400; ++i) c.ready.push_back(0.05 * std::sin(0.7 * i));
  for (int k = 1; k <= YoungConditionLevels::kSizes; ++k) {
    const size_t count = k == 1 && of_one_distance > 0 ? of_one_distance : per_size;
    for (size_t i = 0; i < count; ++i) {
      c.young[k - 1].push_back(-0.3 * (YoungConditionLevels::kSizes + 1 - k) +
                               0.2 * std::sin(1.3 * static_cast<double>(i) + k));
    }
  }
  return c;
}

TEST(YoungConditionLevelsTest, YoungStatisticsAreShiftedOntoTheReadyOnes) {
  const YoungCalibration c = SyntheticYoungCalibration(50);
  const ConditionLevels ready = ConditionLevels::FitAbout(0, c.ready, 0.005);
  const YoungConditionLevels young = YoungConditionLevels::Fit(ready, c.ready, c.young);
  for (int k = 1; k <= YoungConditionLevels::kSizes; ++k) {
    EXPECT_NEAR(young.shift[k - 1], 0.3 * (YoungConditionLevels::kSizes + 1 - k), 0.05) << k;
  }
  // Levels of one young distance as in the baseline: no change; the same levels grown by
  // log 9 (3x noisier sensors): about 9, read as such although a young level sits low.
  const double one = -0.3 * YoungConditionLevels::kSizes;
  EXPECT_EQ(young.Scale({one, one, one}, 1, 25), 1);
  const double nine = young.Scale({one + std::log(9.0), one + std::log(9.0)}, 1, 25);
  EXPECT_GT(nine, 8);
  EXPECT_LT(nine, 25);
  // A ready window's level is not a young one's: no young scale for it.
  EXPECT_EQ(young.Scale({one + std::log(9.0)}, ResidualWindow::kReady, 25), 1);
}

TEST(YoungConditionLevelsTest, TooFewFlightsOrNoReadyTriggerLeaveThemUnset) {
  // Enough in all, too few of one size.
  const YoungCalibration few = SyntheticYoungCalibration(100, YoungConditionLevels::kFewest - 1);
  const ConditionLevels ready = ConditionLevels::FitAbout(0, few.ready, 0.005);
  const double loud = std::log(100.0);
  EXPECT_EQ(YoungConditionLevels::Fit(ready, few.ready, few.young).Scale({loud, loud}, 1, 25), 1);
  const YoungCalibration enough = SyntheticYoungCalibration(50);
  EXPECT_EQ(YoungConditionLevels::Fit(ConditionLevels(), enough.ready, enough.young)
                .Scale({loud, loud}, 1, 25),
            1);
}

}  // namespace
}  // namespace tif
