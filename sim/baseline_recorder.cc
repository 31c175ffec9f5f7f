#include "sim/baseline_recorder.h"

namespace tif::sim {

Frame FrameFromInbox(int64_t step, int receiver, const Inbox& inbox) {
  Frame frame;
  frame.step = step;
  const int n = static_cast<int>(inbox.messages.size());
  frame.senders.reserve(n - 1);
  frame.messages.reserve(n - 1);
  for (int j = 0; j < n; ++j) {
    if (j == receiver) {
      frame.own = inbox.messages[j].payload;
    } else {
      frame.senders.push_back(j);
      frame.messages.push_back(inbox.messages[j].payload);
    }
  }
  return frame;
}

absl::StatusOr<SwarmBaseline> RecordBaseline(const SwarmConfig& config,
                                             const Controller& controller,
                                             const ChannelFactory& channel, int episodes,
                                             uint64_t first_seed) {
  if (episodes <= 0) return absl::InvalidArgumentError("episodes must be positive");
  if (auto s = controller.CheckCompatible(config); !s.ok()) return s;
  auto env = SwarmEnv::Create(config, channel ? channel() : nullptr);
  if (!env.ok()) return env.status();
  const int n = config.num_agents;
  SwarmBaseline baseline(n, std::vector<Episode>(episodes));
  std::vector<Eigen::VectorXd> actions(n);
  for (int e = 0; e < episodes; ++e) {
    auto obs = (*env)->Reset(first_seed + e);
    if (!obs.ok()) return obs.status();
    for (int t = 0; t < config.max_steps; ++t) {
      const auto& infos = (*env)->last_infos();
      for (int i = 0; i < n; ++i) {
        baseline[i][e].push_back(FrameFromInbox(t, i, infos[i].inbox));
        actions[i] = controller.Act(i, (*obs)[i]);
      }
      auto step = (*env)->Step(actions);
      if (!step.ok()) return step.status();
      *obs = std::move(step->observations);
    }
  }
  return baseline;
}

}  // namespace tif::sim
