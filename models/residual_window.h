#ifndef TIF_MODELS_RESIDUAL_WINDOW_H_
#define TIF_MODELS_RESIDUAL_WINDOW_H_

#include <array>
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
  // A young window's level: the same quantile of its 1 to kReady - 1 distances within `cap`,
  // and how many they are; none for a ready window or one with no distance within `cap`. A
  // flight's first steps have only these (YoungConditionLevels reads them).
  struct YoungReading {
    double level;
    int distances;
  };
  std::optional<YoungReading> YoungLevel(double cap) const;
  bool empty() const { return count_ == 0; }
  void Clear() { count_ = next_ = 0; }

 private:
  int Within(double cap) const;          // how many of the kept distances are within `cap`
  double QuantileOf(int within) const;   // the level of the smallest `within` (>= 1) of them
  double arrived_[kWindow] = {};  // log distances in arrival order (a ring)
  double sorted_[kWindow] = {};   // the same, ascending
  int count_ = 0;
  int next_ = 0;
};

// The levels of calibration windows against clean flight: `reference` is the kLevelQuantile
// of the clean log distances, `trigger` how far above it the `levels` went (their 99.5th
// percentile), `margin` a robust spread of the levels. Unset (trigger infinite: never adapt)
// with fewer than 100 of either. `levels` are what Scale will read: the Statistic of a
// receiver's windows at each step of its baseline flights (or single windows' levels, where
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
  // The trigger (the 1 - alpha quantile) and margin of `levels` about a given reference.
  static constexpr double kTriggerAlpha = 0.005;
  static ConditionLevels FitAbout(double reference, std::vector<double> levels, double alpha);
  // The change of conditions the windows' `levels` of one receiver's links say: 1 while their
  // Statistic is within the trigger, else the ratio to the reference plus one margin (in the
  // distances' units), at most `bound`. Empty: 1.
  double Scale(std::vector<double> levels, double bound) const;
};

// The condition scale of a flight's first steps, when a receiver's windows hold fewer than
// ResidualWindow::kReady distances each (a noisier sensor is otherwise unadapted, and flags
// most messages, until the windows are ready). A level of k distances sits lower than a ready
// window's (the upper decile of one distance is that distance): the calibration statistics of
// each k are shifted onto the ready windows' median, then one trigger and margin are set on all
// of them together about the ready windows' reference. Unset (never adapt) with fewer than
// kFewest calibration statistics of some k (a flight gives one of each), fewer than 100 in all,
// or without a ready reference.
struct YoungConditionLevels {
  static constexpr int kSizes = ResidualWindow::kReady - 1;
  static constexpr size_t kFewest = 20;
  // The trigger errs toward adapting, unlike the ready windows' (ConditionLevels::kTriggerAlpha):
  // a young scale lasts only until the windows are ready, so one set off in clean flight widens
  // a few steps' gates, while one that stays unset lets a noisier flight start with most of its
  // messages flagged.
  static constexpr double kTriggerAlpha = 0.2;
  std::array<double, kSizes> shift{};  // [k - 1]: added to a statistic of k distances
  ConditionLevels levels;              // of the shifted statistics
  // `young[k - 1]`: calibration statistics of windows with k distances; `ready_levels` the
  // ready windows' statistics and `ready` their fitted levels.
  static YoungConditionLevels Fit(const ConditionLevels& ready,
                                  const std::vector<double>& ready_levels,
                                  const std::array<std::vector<double>, kSizes>& young);
  // As ConditionLevels::Scale for the levels of young windows, the fullest holding
  // `distances` (1 to kSizes) within the cap: its shift applies to all (the fullest, because a
  // sender can only lower it, with a distance beyond the cap, and a smaller shift lowers the
  // scale).
  double Scale(std::vector<double> levels, int distances, double bound) const;
};

}  // namespace tif

#endif  // TIF_MODELS_RESIDUAL_WINDOW_H_
