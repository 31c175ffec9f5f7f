// tif-sim: train the MAPPO formation policy and evaluate controllers on the 2D swarm.
//
//   tif-sim train --agents 3 --steps 2000000 --seed 1 --out models/policy_3drones.tifp
//   tif-sim evaluate --policy models/policy_3drones.tifp --episodes 100 --first_seed 100000
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_format.h"
#include "sim/evaluation.h"
#include "sim/mappo_policy.h"
#include "sim/mappo_trainer.h"

ABSL_FLAG(int, agents, 3, "number of drones (2..64)");
ABSL_FLAG(int64_t, steps, 2'000'000, "train: environment steps");
ABSL_FLAG(uint64_t, seed, 1, "train: run seed");
ABSL_FLAG(int, epochs, 10, "train: PPO epochs per update");
ABSL_FLAG(int, episodes_per_update, 5, "train: episodes per PPO update");
ABSL_FLAG(double, lr, 5e-4, "train: Adam learning rate (actor and critic)");
ABSL_FLAG(double, entropy_coef, 0.01, "train: entropy bonus coefficient");
ABSL_FLAG(int, threads, 2, "worker threads");
ABSL_FLAG(int, log_every, 20, "train: print progress every N updates");
ABSL_FLAG(std::string, out, "policy.tifp", "train: where to write the policy");
ABSL_FLAG(std::string, policy, "", "evaluate: policy file to evaluate (empty: baselines only)");
ABSL_FLAG(int, episodes, 100, "evaluate: number of episodes");
ABSL_FLAG(uint64_t, first_seed, 100000, "evaluate: seed of the first episode (then +1 each)");

namespace tif::sim {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "tif-sim: %s\n", std::string(status.ToString()).c_str());
  return 1;
}

int Train() {
  SwarmConfig config;
  config.num_agents = absl::GetFlag(FLAGS_agents);
  MappoOptions options;
  options.total_steps = absl::GetFlag(FLAGS_steps);
  options.seed = absl::GetFlag(FLAGS_seed);
  options.epochs = absl::GetFlag(FLAGS_epochs);
  options.episodes_per_update = absl::GetFlag(FLAGS_episodes_per_update);
  options.learning_rate = absl::GetFlag(FLAGS_lr);
  options.entropy_coef = absl::GetFlag(FLAGS_entropy_coef);
  options.threads = absl::GetFlag(FLAGS_threads);
  auto trainer = MappoTrainer::Create(config, options);
  if (!trainer.ok()) return Fail(trainer.status());
  const int log_every = std::max(1, absl::GetFlag(FLAGS_log_every));
  std::printf("training MAPPO: %d drones, %lld steps (%d updates), seed %llu\n",
              config.num_agents, static_cast<long long>(options.total_steps),
              (*trainer)->total_updates(), static_cast<unsigned long long>(options.seed));
  auto status = (*trainer)->Train([&](const TrainingProgress& p) {
    if (p.update % log_every != 0 && p.update != p.total_updates) return;
    const double eta = (p.total_updates - p.update) * p.elapsed_seconds / p.update;
    std::printf(
        "update %5d/%d  steps %8lld  return %8.2f  form.err %6.3f m  steady %6.3f m  "
        "no-coll %3.0f%%  std %.3f  %6.0f steps/s  eta %4.0f s\n",
        p.update, p.total_updates, static_cast<long long>(p.steps), p.mean_episode_return,
        p.mean_formation_error, p.steady_formation_error, 100 * p.collision_free_fraction,
        p.policy_std, p.steps_per_second, eta);
    std::fflush(stdout);
  });
  if (!status.ok()) return Fail(status);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (auto s = (*trainer)->Policy().SaveFile(out); !s.ok()) return Fail(s);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

int Evaluate() {
  SwarmConfig config;
  config.num_agents = absl::GetFlag(FLAGS_agents);
  const int episodes = absl::GetFlag(FLAGS_episodes);
  const uint64_t first_seed = absl::GetFlag(FLAGS_first_seed);
  const int threads = absl::GetFlag(FLAGS_threads);
  const ChannelFactory clean = [] { return std::make_unique<CleanChannel>(); };
  const ChannelFactory frozen = [] { return std::make_unique<FrozenAtStartChannel>(); };

  std::vector<EvaluationSummary> rows;
  auto run = [&](const Controller& c, const std::string& channel_name,
                 const ChannelFactory& channel) -> absl::Status {
    auto metrics = RunEpisodes(config, c, channel, episodes, first_seed, threads);
    if (!metrics.ok()) return metrics.status();
    rows.push_back(Summarize(c.name(), channel_name, *metrics, config.num_agents));
    return absl::OkStatus();
  };
  const std::string policy_path = absl::GetFlag(FLAGS_policy);
  if (!policy_path.empty()) {
    auto policy = MappoPolicy::LoadFile(policy_path);
    if (!policy.ok()) return Fail(policy.status());
    if (auto s = policy->CheckCompatible(config); !s.ok()) return Fail(s);
    if (auto s = run(*policy, "clean", clean); !s.ok()) return Fail(s);
    if (auto s = run(*policy, "peers frozen at t0", frozen); !s.ok()) return Fail(s);
  }
  if (auto s = run(ProportionalController(), "clean", clean); !s.ok()) return Fail(s);
  if (auto s = run(ZeroController(), "clean", clean); !s.ok()) return Fail(s);
  std::printf("%d drones, %d episodes (seeds %llu..%llu), slot spacing %.1f m\n\n",
              config.num_agents, episodes, static_cast<unsigned long long>(first_seed),
              static_cast<unsigned long long>(first_seed + episodes - 1), config.spacing);
  std::fputs(FormatEvaluationTable(rows).c_str(), stdout);
  std::printf("\nsteady error = mean over the last 50 of 200 steps; min sep = mean (worst) "
              "minimum pairwise distance; no-coll = episodes without a contact < %.1f m\n",
              config.collision_distance);
  return 0;
}

}  // namespace
}  // namespace tif::sim

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "tif-sim train|evaluate [flags]\n"
      "  train     trains the MAPPO policy on a clean channel and writes --out\n"
      "  evaluate  runs --policy and the reference controllers for --episodes seeded episodes");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() != 2) {
    std::fprintf(stderr, "tif-sim: expected one command, train or evaluate (see --help)\n");
    return 2;
  }
  const std::string command = args[1];
  if (command == "train") return tif::sim::Train();
  if (command == "evaluate") return tif::sim::Evaluate();
  std::fprintf(stderr, "tif-sim: unknown command '%s', expected train or evaluate\n",
               command.c_str());
  return 2;
}
