#include "models/residual_window.h"

#include <algorithm>
#include <cmath>

#include "models/order_statistics.h"

namespace tif {

void ResidualWindow::Add(double distance) {
  if (std::isnan(distance)) return;
  // A log, so that one enormous distance (a random value) counts as one large value, not as
  // an overflow; distances of zero (a noiseless exact relation) are floored.
  const double level = std::log(std::clamp(distance, 1e-300, 1e300));
  double* const end = sorted_ + count_;
  if (count_ == kWindow) {
    // The oldest distance leaves both orders.
    double* const oldest = std::lower_bound(sorted_, end, arrived_[next_]);
    std::copy(oldest + 1, end, oldest);
    --count_;
  }
  double* const at = std::upper_bound(sorted_, sorted_ + count_, level);
  std::copy_backward(at, sorted_ + count_, sorted_ + count_ + 1);
  *at = level;
  ++count_;
  arrived_[next_] = level;
  next_ = (next_ + 1) % kWindow;
}

int ResidualWindow::Within(double cap) const {
  if (!(cap >= 0)) return 0;  // no cap is no distance, not every distance
  const double log_cap = std::log(std::clamp(cap, 1e-300, 1e300));
  return static_cast<int>(std::upper_bound(sorted_, sorted_ + count_, log_cap) - sorted_);
}

double ResidualWindow::QuantileOf(int within) const {
  return sorted_[static_cast<int>(kLevelQuantile * (within - 1) + 0.5)];
}

std::optional<double> ResidualWindow::Level(double cap) const {
  const int within = Within(cap);
  if (within < kReady) return std::nullopt;
  return QuantileOf(within);
}

std::optional<ResidualWindow::YoungReading> ResidualWindow::YoungLevel(double cap) const {
  const int within = Within(cap);
  if (within < 1 || within >= kReady) return std::nullopt;
  return YoungReading{QuantileOf(within), within};
}

ConditionLevels ConditionLevels::Fit(std::vector<double> logs, std::vector<double> levels) {
  if (logs.size() < 100 || levels.size() < 100) return ConditionLevels();
  const size_t k =
      static_cast<size_t>(ResidualWindow::kLevelQuantile * (logs.size() - 1) + 0.5);
  std::nth_element(logs.begin(), logs.begin() + k, logs.end());
  return FitAbout(logs[k], std::move(levels), kTriggerAlpha);
}

ConditionLevels ConditionLevels::FitAbout(double reference, std::vector<double> levels, double alpha) {
  ConditionLevels out;
  if (levels.size() < 100) return out;
  out.reference = reference;
  for (double& l : levels) l -= out.reference;
  out.trigger = std::max(0.0, ConformalQuantile(levels, alpha));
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

YoungConditionLevels YoungConditionLevels::Fit(
    const ConditionLevels& ready, const std::vector<double>& ready_levels,
    const std::array<std::vector<double>, kSizes>& young) {
  YoungConditionLevels out;
  if (!(ready.trigger < ConditionLevels().trigger) || ready_levels.empty()) return out;  // unset
  const double ready_center = Median(ready_levels);
  std::vector<double> shifted;
  for (int k = 0; k < kSizes; ++k) {
    if (young[k].size() < kFewest) return out;
    out.shift[k] = ready_center - Median(young[k]);
    for (const double l : young[k]) shifted.push_back(l + out.shift[k]);
  }
  out.levels = ConditionLevels::FitAbout(ready.reference, std::move(shifted), kTriggerAlpha);
  return out;
}

double YoungConditionLevels::Scale(std::vector<double> levels, int distances,
                                   double bound) const {
  if (levels.empty() || distances < 1 || distances > kSizes) return 1;
  for (double& l : levels) l += shift[distances - 1];
  return this->levels.Scale(std::move(levels), bound);
}

}  // namespace tif
