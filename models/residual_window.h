#ifndef TIF_MODELS_RESIDUAL_WINDOW_H_
#define TIF_MODELS_RESIDUAL_WINDOW_H_

#include <vector>

namespace tif {

// The recent size of one link's residuals: the upper quartile of the log distances of its
// last kWindow messages. A quantile, so that a compromise that hits a share of a link's
// messages (bursts, independent corruption) barely moves it, while a change of conditions that
// widens every residual moves it at once; the upper quartile rather than the median because
// a change often widens some directions more than others (sensor noise grows, the process
// noise does not), and the gate's false alarms come from the widest.
class ResidualWindow {
 public:
  static constexpr int kWindow = 96;
  static constexpr double kLevelQuantile = 0.9;
  static constexpr int kReady = 2;  // messages before the window has a level
  // Messages before a window's level is settled: a younger one wanders much more, so the
  // trigger is set on settled windows alone (the first steps of a flight would otherwise set
  // it for the whole flight), and a young window past it widens the gates early.
  static constexpr int kSettled = kWindow / 4;
  // A distance above `cap` is left out: a gross outlier is a compromise or a fault, not a
  // condition (a compromise that hits every link at some rate would otherwise look like one).
  void Add(double distance, double cap);
  bool ready() const { return count_ >= kReady; }
  bool settled() const { return count_ >= kSettled; }
  // REQUIRES: ready().
  double Level() const;
  void Clear() { count_ = next_ = 0; }

 private:
  double values_[kWindow] = {};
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
