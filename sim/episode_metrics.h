// Mission metrics of one episode, accumulated step by step from the environment's ground truth.
#ifndef TIF_SIM_EPISODE_METRICS_H_
#define TIF_SIM_EPISODE_METRICS_H_

#include <limits>
#include <vector>

#include "sim/swarm_env.h"

namespace tif::sim {

struct EpisodeMetrics {
  double mean_formation_error = 0;    // mean over agents and steps 1..T of |p_i - slot_i|
  double steady_formation_error = 0;  // the same over the last `steady_window` steps
  double min_separation = std::numeric_limits<double>::infinity();  // over all pairs and steps
  int collisions = 0;  // pair contacts: a pair coming within collision_distance (once per contact)
  double total_reward = 0;  // sum over agents and steps
  int steps = 0;
};

class EpisodeMetricsAccumulator {
 public:
  explicit EpisodeMetricsAccumulator(const SwarmConfig& config, int steady_window = 50);
  // Call after every Step with the environment in its post-step state.
  void Observe(const SwarmEnv& env, const StepResult& result);
  EpisodeMetrics Finish() const;

 private:
  SwarmConfig config_;
  int steady_window_;
  std::vector<double> step_errors_;  // mean over agents, per step
  std::vector<bool> in_contact_;     // per pair
  EpisodeMetrics metrics_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_EPISODE_METRICS_H_
