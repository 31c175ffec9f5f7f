// Runs a controller for seeded episodes and summarises the mission metrics.
#ifndef TIF_SIM_EVALUATION_H_
#define TIF_SIM_EVALUATION_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "sim/channel.h"
#include "sim/controller.h"
#include "sim/episode_metrics.h"
#include "sim/swarm_env.h"

namespace tif::sim {

struct MetricSummary {
  double mean = 0;
  double stddev = 0;
};

struct EvaluationSummary {
  std::string controller;
  std::string channel;
  int episodes = 0;
  MetricSummary formation_error;
  MetricSummary steady_formation_error;
  MetricSummary min_separation;
  double worst_min_separation = 0;
  double collision_free_fraction = 0;
  MetricSummary episode_return;  // per drone
};

using ChannelFactory = std::function<std::unique_ptr<Channel>()>;

// Episode e uses seed first_seed + e. One environment per thread; the result is independent of
// the thread count.
absl::StatusOr<std::vector<EpisodeMetrics>> RunEpisodes(const SwarmConfig& config,
                                                        const Controller& controller,
                                                        const ChannelFactory& channel,
                                                        int episodes, uint64_t first_seed,
                                                        int threads = 2);

EvaluationSummary Summarize(const std::string& controller, const std::string& channel,
                            const std::vector<EpisodeMetrics>& episodes, int num_agents);

// A fixed-width text table of the summaries, one row each.
std::string FormatEvaluationTable(const std::vector<EvaluationSummary>& rows);

}  // namespace tif::sim

#endif  // TIF_SIM_EVALUATION_H_
