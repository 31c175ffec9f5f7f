#ifndef TIF_MODELS_RESIDUAL_WINDOW_H_
#define TIF_MODELS_RESIDUAL_WINDOW_H_

#include <optional>
#include <vector>

namespace tif {

// The recent size of one link's residuals: the upper decile of the log distances of its
// last kWindow messages. A quantile, so that a compromise that hits a share of a link's
// messages (bursts, independent corruption) barely moves it, while a change of conditions that
// widens every residual moves it at once; the upper decile rather than the median because
// a change often widens some directions more than others (sensor noise grows, the process
// noise does not), and the gate's false alarms come from the widest.
class ResidualWindow {
 public:
  static constexpr int kWindow = 96;
  static constexpr double kLevelQuantile = 0.9;
  static constexpr int kReady = 4;  // distances within the cap before the window has a level
  // Keeps the last kWindow distances (a NaN is no distance and is left out).
  void Add(double distance);
  // The level of the kept distances up to `cap`; none with fewer than kReady of them. A distance
  // above the cap is a gross outlier, a compromise or a fault, not a condition (a compromise
  // that hits every link at some rate would otherwise look like one). The cap is applied when
  // the level is read, not when the distance arrives, so that distances left out under a
  // narrow gate count once the gate has widened: a change of conditions is followed at once
  // rather than as fast as the windows refill.
  std::optional<double> Level(double cap) const;
  void Clear() { count_ = next_ = 0; }

 private:
  double arrived_[kWindow] = {};  // log distances in arrival order (a ring)
  double sorted_[kWindow] = {};   // the same, ascending
  int count_ = 0;
  int next_ = 0;
};

// The levels of calibration windows against clean flight: `reference` is the kLevelQuantile
// of the clean log distances, `trigger` how far above it the `levels` went (their 99.5th
// percentile), `margin` a robust spread of the levels. Unset (trigger infinite: never adapt)
// with fewer than 100 of either. `levels` are what Scale will read: the Statistic of a
// receiver's windows at each step of its calibration flights (or single windows' levels, where
// the links' flights are unknown).
struct ConditionLevels {
  // What the scale reads from the levels of one receiver's windows: the k-th smallest with
  // k = floor((n - 1) / 2), so that fewer than half of the links (a compromised minority)
  // cannot push it above an honest link's level (two links: the smaller). REQUIRES: non-empty.
  static double Statistic(std::vector<double> levels);
  double reference = 0;
  double trigger = 1e300;
  double margin = 0;
  static ConditionLevels Fit(std::vector<double> logs, std::vector<double> levels);
  // The change of conditions the windows' `levels` of one receiver's links say: 1 while their
  // Statistic is within the trigger, else the ratio to the reference plus one margin (in the
  // distances' units), at most `bound`. Empty: 1.
  double Scale(std::vector<double> levels, double bound) const;
};

}  // namespace tif

#endif  // TIF_MODELS_RESIDUAL_WINDOW_H_
