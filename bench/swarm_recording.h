// Clean flights of the proportional controller (which needs no peers, so the same flights serve
// every detector) recorded compactly for the benchmarks, and the frames a receiver gets from
// them. In a clean channel every receiver hears the same broadcast, so one payload per sender
// and step is enough (64 drones x 100 flights would otherwise hold 80 million message copies).
#ifndef TIF_BENCH_SWARM_RECORDING_H_
#define TIF_BENCH_SWARM_RECORDING_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"
#include "sim/controller.h"
#include "sim/swarm_env.h"
#include "tif/v1/trust_service.pb.h"

namespace tif::bench {

using Broadcasts = std::vector<std::vector<std::vector<Eigen::VectorXd>>>;  // [e][t][sender]

inline Broadcasts RecordBroadcasts(const sim::SwarmConfig& config, int episodes, uint64_t seed) {
  auto env = *sim::SwarmEnv::Create(config);
  const sim::ProportionalController controller;
  const int n = config.num_agents;
  Broadcasts out(episodes);
  std::vector<Eigen::VectorXd> actions(n);
  for (int e = 0; e < episodes; ++e) {
    auto obs = *env->Reset(seed + e);
    for (int t = 0; t < config.max_steps; ++t) {
      const auto& infos = env->last_infos();
      std::vector<Eigen::VectorXd> payloads(n);
      for (int j = 0; j < n; ++j) payloads[j] = infos[(j + 1) % n].inbox.messages[j].payload;
      out[e].push_back(std::move(payloads));
      for (int i = 0; i < n; ++i) actions[i] = controller.Act(i, obs[i]);
      obs = env->Step(actions)->observations;
    }
  }
  return out;
}

// What `receiver` gets at `step`: its own state and every peer's broadcast (2D messages).
inline tif::v1::Frame FrameOf(int64_t step, int receiver,
                              const std::vector<Eigen::VectorXd>& payloads) {
  tif::v1::Frame f;
  f.set_step(step);
  f.mutable_own()->Add(payloads[receiver].data(), payloads[receiver].data() + 4);
  for (int j = 0; j < static_cast<int>(payloads.size()); ++j) {
    if (j == receiver) continue;
    auto* m = f.add_messages();
    m->set_sender(j);
    m->mutable_values()->Add(payloads[j].data(), payloads[j].data() + 4);
  }
  return f;
}

}  // namespace tif::bench

#endif  // TIF_BENCH_SWARM_RECORDING_H_
