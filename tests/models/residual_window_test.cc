#include "models/residual_window.h"

#include <cmath>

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

}  // namespace
}  // namespace tif
