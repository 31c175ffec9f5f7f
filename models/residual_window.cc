#include "models/residual_window.h"

#include <algorithm>
#include <cmath>

#include "models/order_statistics.h"

namespace tif {

void ResidualWindow::Add(double distance, double cap) {
  if (!(distance <= cap)) return;
  // A log, so that one enormous distance (a random value) counts as one large value, not as
  // an overflow; distances of zero (a noiseless exact relation) are floored.
  const double level = std::log(std::clamp(distance, 1e-300, 1e300));
  values_[next_] = std::isfinite(level) ? level : 690.0;
  next_ = (next_ + 1) % kWindow;
  count_ = std::min(count_ + 1, kWindow);
}

double ResidualWindow::Level() const {
  double sorted[kWindow];
  std::copy(values_, values_ + count_, sorted);
  const int k = static_cast<int>(kLevelQuantile * (count_ - 1) + 0.5);
  std::nth_element(sorted, sorted + k, sorted + count_);
  return sorted[k];
}

ConditionLevels ConditionLevels::Fit(std::vector<double> logs, std::vector<double> levels) {
  ConditionLevels out;
  if (logs.size() < 100 || levels.size() < 100) return out;
  const size_t k =
      static_cast<size_t>(ResidualWindow::kLevelQuantile * (logs.size() - 1) + 0.5);
  std::nth_element(logs.begin(), logs.begin() + k, logs.end());
  out.reference = logs[k];
  for (double& l : levels) l -= out.reference;
  out.trigger = std::max(0.0, ConformalQuantile(levels, 0.005));
  const double center = Median(levels);
  std::vector<double> deviations;
  for (const double l : levels) deviations.push_back(std::abs(l - center));
  out.margin = 1.4826 * Median(deviations);
  return out;
}

double ConditionLevels::Statistic(std::vector<double> levels) {
  const size_t k = (levels.size() - 1) / 2;
  std::nth_element(levels.begin(), levels.begin() + k, levels.end());
  return levels[k];
}

double ConditionLevels::Scale(std::vector<double> levels, double bound) const {
  if (levels.empty() || !(bound > 1)) return 1;
  const double excess = Statistic(std::move(levels)) - reference;
  if (!(excess > trigger)) return 1;
  // Plus one spread of a window's level: the false alarms grow much faster when the scale
  // falls short than they fall when it overshoots.
  return std::min(std::exp(excess + margin), bound);
}

}  // namespace tif
