#include "sim/evaluation.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "common/parallel.h"

namespace tif::sim {
namespace {

MetricSummary Summarise(const std::vector<double>& v) {
  MetricSummary s;
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= v.size();
  for (double x : v) s.stddev += (x - s.mean) * (x - s.mean);
  s.stddev = std::sqrt(s.stddev / v.size());
  return s;
}

}  // namespace

absl::StatusOr<std::vector<EpisodeMetrics>> RunEpisodes(const SwarmConfig& config,
                                                        const Controller& controller,
                                                        const ChannelFactory& channel,
                                                        int episodes, uint64_t first_seed,
                                                        int threads) {
  if (episodes <= 0) return absl::InvalidArgumentError("episodes must be positive");
  if (auto s = controller.CheckCompatible(config); !s.ok()) return s;
  std::vector<EpisodeMetrics> results(episodes);
  std::vector<absl::Status> statuses(episodes);
  const int workers = std::max(1, std::min(threads, episodes));
  auto work = [&](int w) {
    auto env = SwarmEnv::Create(config, channel ? channel() : nullptr);
    if (!env.ok()) {
      for (int e = w; e < episodes; e += workers) statuses[e] = env.status();
      return;
    }
    for (int e = w; e < episodes; e += workers) {
      auto obs = (*env)->Reset(first_seed + e);
      if (!obs.ok()) {
        statuses[e] = obs.status();
        continue;
      }
      EpisodeMetricsAccumulator acc(config);
      std::vector<Eigen::VectorXd> actions(config.num_agents);
      for (int t = 0; t < config.max_steps; ++t) {
        for (int i = 0; i < config.num_agents; ++i) actions[i] = controller.Act(i, (*obs)[i]);
        auto step = (*env)->Step(actions);
        if (!step.ok()) {
          statuses[e] = step.status();
          break;
        }
        acc.Observe(**env, *step);
        *obs = std::move(step->observations);
      }
      results[e] = acc.Finish();
    }
  };
  RunOnThreads(workers, work);
  for (const auto& s : statuses) {
    if (!s.ok()) return s;
  }
  return results;
}

EvaluationSummary Summarize(const std::string& controller, const std::string& channel,
                            const std::vector<EpisodeMetrics>& episodes, int num_agents) {
  EvaluationSummary s;
  s.controller = controller;
  s.channel = channel;
  s.episodes = static_cast<int>(episodes.size());
  std::vector<double> fe, ss, sep, ret;
  int collision_free = 0;
  s.worst_min_separation = episodes.empty() ? 0 : episodes.front().min_separation;
  for (const auto& m : episodes) {
    fe.push_back(m.mean_formation_error);
    ss.push_back(m.steady_formation_error);
    sep.push_back(m.min_separation);
    ret.push_back(m.total_reward / num_agents);
    collision_free += m.collisions == 0 ? 1 : 0;
    s.worst_min_separation = std::min(s.worst_min_separation, m.min_separation);
  }
  s.formation_error = Summarise(fe);
  s.steady_formation_error = Summarise(ss);
  s.min_separation = Summarise(sep);
  s.episode_return = Summarise(ret);
  s.collision_free_fraction = episodes.empty() ? 0 : static_cast<double>(collision_free) / episodes.size();
  return s;
}

std::string FormatEvaluationTable(const std::vector<EvaluationSummary>& rows) {
  std::string out = absl::StrFormat(
      "| %-14s | %-18s | %8s | %-17s | %-17s | %-13s | %9s | %14s |\n", "controller", "channel",
      "episodes", "formation err (m)", "steady err (m)", "min sep (m)", "no-coll %",
      "return/drone");
  out += "|----------------|--------------------|----------|-------------------|-------------------|"
         "---------------|-----------|----------------|\n";
  for (const auto& r : rows) {
    out += absl::StrFormat(
        "| %-14s | %-18s | %8d | %7.3f +- %6.3f | %7.3f +- %6.3f | %5.2f (>=%4.2f) | %9.1f | "
        "%7.1f +- %4.1f |\n",
        r.controller, r.channel, r.episodes, r.formation_error.mean, r.formation_error.stddev,
        r.steady_formation_error.mean, r.steady_formation_error.stddev, r.min_separation.mean,
        r.worst_min_separation, 100.0 * r.collision_free_fraction, r.episode_return.mean,
        r.episode_return.stddev);
  }
  return out;
}

}  // namespace tif::sim
