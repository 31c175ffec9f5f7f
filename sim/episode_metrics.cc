#include "sim/episode_metrics.h"

#include <algorithm>
#include <numeric>

namespace tif::sim {

EpisodeMetricsAccumulator::EpisodeMetricsAccumulator(const SwarmConfig& config, int steady_window)
    : config_(config),
      steady_window_(steady_window),
      in_contact_(config.num_agents * config.num_agents, false) {}

void EpisodeMetricsAccumulator::Observe(const SwarmEnv& env, const StepResult& result) {
  const int n = env.num_agents();
  double error = 0;
  for (int i = 0; i < n; ++i) {
    error += result.infos[i].formation_error;
    metrics_.total_reward += result.rewards[i];
  }
  step_errors_.push_back(error / n);
  const auto& p = env.positions();
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      const double d = (p[i] - p[j]).norm();
      metrics_.min_separation = std::min(metrics_.min_separation, d);
      const bool contact = d < config_.collision_distance;
      if (contact && !in_contact_[i * n + j]) ++metrics_.collisions;
      in_contact_[i * n + j] = contact;
    }
  }
  ++metrics_.steps;
}

EpisodeMetrics EpisodeMetricsAccumulator::Finish() const {
  EpisodeMetrics m = metrics_;
  if (step_errors_.empty()) return m;
  m.mean_formation_error =
      std::accumulate(step_errors_.begin(), step_errors_.end(), 0.0) / step_errors_.size();
  const size_t window = std::min<size_t>(steady_window_, step_errors_.size());
  m.steady_formation_error =
      std::accumulate(step_errors_.end() - window, step_errors_.end(), 0.0) / window;
  return m;
}

}  // namespace tif::sim
