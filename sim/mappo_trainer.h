// MAPPO (Yu et al., 2021) with centralised training and decentralised execution. Two layouts:
//   - per drone (the default, as in light_mappo and the paper's section 4.2.2): one actor per
//     drone reading its own observation, one critic per drone reading the global state;
//   - parameter sharing (share_parameters): one actor reading the observation plus the drone's
//     one-hot id and one critic reading the global state plus that id, learning from every
//     drone's samples at once. Its cost per update does not grow with the number of networks, and
//     each network sees N times the data: the layout for big swarms.
// PPO clipping, GAE with bootstrapping on truncation, value normalisation, entropy bonus,
// orthogonal initialisation, Adam with global-norm gradient clipping and a linearly decayed
// learning rate. The environment's spatial_dims (2 or 3) sets the action and observation sizes.
//
// Determinism: episode k of the run is reset with a seed derived from (seed, k) and samples its
// actions from a generator seeded the same way; rollout workers take episodes round-robin and
// their buffers are joined in episode order, so the result does not depend on the thread count.
#ifndef TIF_SIM_MAPPO_TRAINER_H_
#define TIF_SIM_MAPPO_TRAINER_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "models/mlp.h"
#include "models/running_normalizer.h"
#include "sim/mappo_policy.h"
#include "sim/swarm_env.h"

namespace tif::sim {

struct MappoOptions {
  int64_t total_steps = 2'000'000;  // environment steps (each moves every drone once)
  int episodes_per_update = 5;      // 1,000 steps per update with 200-step episodes
  int epochs = 10;                  // full-batch PPO epochs per update
  double learning_rate = 5e-4;      // actor and critic
  double final_learning_rate_fraction = 0.1;
  double gamma = 0.99;
  double gae_lambda = 0.95;
  double clip = 0.2;
  double value_clip = 0.2;          // on normalised values
  double entropy_coef = 0.01;
  double max_grad_norm = 10.0;
  int hidden_size = 64;             // two hidden layers, tanh
  double initial_log_std = -0.5;    // std 0.6 of the action scale: little clipping at start
  uint64_t seed = 1;
  int threads = 2;
  bool share_parameters = false;    // one actor and one critic for every drone (see above)
};

absl::Status ValidateOptions(const MappoOptions& options);

struct TrainingProgress {
  int update = 0;
  int total_updates = 0;
  int64_t steps = 0;
  double mean_episode_return = 0;    // per drone, over this update's episodes
  double mean_formation_error = 0;   // m, over this update's episodes
  double steady_formation_error = 0;
  double collision_free_fraction = 0;
  double policy_std = 0;             // mean action std (units of max speed)
  double steps_per_second = 0;       // since the start of training
  double elapsed_seconds = 0;
};

class MappoTrainer {
 public:
  static absl::StatusOr<std::unique_ptr<MappoTrainer>> Create(const SwarmConfig& config,
                                                              const MappoOptions& options);
  ~MappoTrainer();

  // Runs updates until total_steps; calls `on_update` after every update.
  absl::Status Train(const std::function<void(const TrainingProgress&)>& on_update = {});
  // Runs exactly `count` more updates (tests use this for short runs).
  absl::StatusOr<TrainingProgress> RunUpdates(int count);

  // The current actors, frozen (normalisers included) as a deployable policy.
  MappoPolicy Policy() const;
  int total_updates() const;

 private:
  struct AgentLearner;
  struct EpisodeBuffer;

  MappoTrainer(const SwarmConfig& config, const MappoOptions& options);
  absl::Status CollectEpisode(SwarmEnv& env, int64_t episode_index, EpisodeBuffer& out) const;
  absl::StatusOr<TrainingProgress> Update();
  // Plays this update's episodes on the rollout workers into `buffers` (one per episode).
  absl::Status CollectEpisodes(std::vector<EpisodeBuffer>& buffers);
  // One PPO update of `learner` from the samples of `agents` (its drone, or all when shared).
  void LearnFrom(AgentLearner& learner, const std::vector<int>& agents,
                 const std::vector<EpisodeBuffer>& buffers, double lr) const;

  struct LearnBatch;
  class BlockPasses;
  // The samples of `agents` side by side (agent-major, then episode, then step), with their
  // advantages (GAE) and the critic's values before the update.
  LearnBatch GatherBatch(AgentLearner& learner, const std::vector<int>& agents,
                         const std::vector<EpisodeBuffer>& buffers) const;
  // One epoch's step of the actor (clipped surrogate plus entropy bonus) on normalised
  // observations `obs` and normalised advantages `adv`.
  void ActorEpoch(AgentLearner& learner, BlockPasses& passes, const LearnBatch& batch,
                  const Eigen::MatrixXd& obs, const Eigen::VectorXd& adv) const;
  // One epoch's step of the critic (clipped value loss on normalised returns `targets`).
  void CriticEpoch(AgentLearner& learner, BlockPasses& passes, const Eigen::MatrixXd& states,
                   const Eigen::RowVectorXd& old_values,
                   const Eigen::RowVectorXd& targets) const;
  // The episode figures of `buffers` averaged into `p`, and the policies' mean spread.
  void Summarize(const std::vector<EpisodeBuffer>& buffers, TrainingProgress& p) const;

  SwarmConfig config_;
  MappoOptions options_;
  std::vector<std::unique_ptr<AgentLearner>> learners_;
  std::vector<std::unique_ptr<SwarmEnv>> envs_;  // one per rollout worker
  int update_ = 0;
  int64_t steps_ = 0;
  int64_t episodes_ = 0;
  double elapsed_seconds_ = 0;
};

}  // namespace tif::sim

#endif  // TIF_SIM_MAPPO_TRAINER_H_
