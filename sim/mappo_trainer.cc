#include "sim/mappo_trainer.h"

#include <chrono>
#include <cmath>
#include <numbers>
#include <random>

#include "absl/strings/str_cat.h"
#include "common/parallel.h"
#include "sim/episode_metrics.h"

namespace tif::sim {
namespace {

uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

uint64_t EpisodeSeed(uint64_t run_seed, int64_t episode) {
  return SplitMix64(SplitMix64(run_seed) ^ static_cast<uint64_t>(episode));
}

constexpr double kHalfLog2Pi = 0.91893853320467274178;  // 0.5 * log(2 pi)

// A shared learner's batch (every drone's samples) is split into this many column blocks whose
// forward and backward passes run in parallel; the block gradients are added in block order, so
// the result depends on this constant and not on the thread count.
constexpr int kSharedBlocks = 4;

}  // namespace

struct MappoTrainer::AgentLearner {
  Mlp actor;
  Eigen::VectorXd log_std;
  Mlp critic;
  RunningNormalizer observation_normalizer;
  RunningNormalizer state_normalizer;
  RunningNormalizer value_normalizer;
  Adam actor_optimizer;
  Adam critic_optimizer;
};

struct MappoTrainer::EpisodeBuffer {
  std::vector<Eigen::MatrixXd> observations;  // per agent, O x T, raw (no id)
  std::vector<Eigen::MatrixXd> actions;       // per agent, A x T, Gaussian samples
  std::vector<Eigen::VectorXd> log_probs;     // per agent, T
  std::vector<Eigen::VectorXd> rewards;       // per agent, T
  Eigen::MatrixXd states;                     // S x (T + 1); the last column bootstraps
  EpisodeMetrics metrics;
};

absl::Status ValidateOptions(const MappoOptions& o) {
  if (o.total_steps <= 0 || o.episodes_per_update <= 0 || o.epochs <= 0 || o.hidden_size <= 0 ||
      o.threads <= 0) {
    return absl::InvalidArgumentError(
        "total_steps, episodes_per_update, epochs, hidden_size and threads must be positive");
  }
  if (!(o.learning_rate > 0) || !(o.gamma > 0 && o.gamma <= 1) ||
      !(o.gae_lambda >= 0 && o.gae_lambda <= 1) || !(o.clip > 0)) {
    return absl::InvalidArgumentError(
        "expected learning_rate > 0, gamma in (0, 1], gae_lambda in [0, 1], clip > 0");
  }
  return absl::OkStatus();
}

MappoTrainer::MappoTrainer(const SwarmConfig& config, const MappoOptions& options)
    : config_(config), options_(options) {}

MappoTrainer::~MappoTrainer() = default;

absl::StatusOr<std::unique_ptr<MappoTrainer>> MappoTrainer::Create(const SwarmConfig& config,
                                                                   const MappoOptions& options) {
  if (auto s = ValidateConfig(config); !s.ok()) return s;
  if (auto s = ValidateOptions(options); !s.ok()) return s;
  std::unique_ptr<MappoTrainer> trainer(new MappoTrainer(config, options));
  // A shared learner reads the drone's one-hot id after its observation (actor) and after the
  // global state (critic: each drone has its own rewards, so its own values).
  const int id_size = options.share_parameters ? config.num_agents : 0;
  const int obs = ObservationSize(config.num_agents, config.spatial_dims) + id_size;
  const int state = StateSize(config.num_agents, config.spatial_dims) + id_size;
  const int action = ActionSize(config.spatial_dims);
  const std::vector<int> hidden = {options.hidden_size, options.hidden_size};
  AdamOptions adam;
  adam.learning_rate = options.learning_rate;
  adam.max_grad_norm = options.max_grad_norm;
  const int num_learners = options.share_parameters ? 1 : config.num_agents;
  for (int i = 0; i < num_learners; ++i) {
    const uint64_t seed = SplitMix64(options.seed * 1000003 + i);
    auto actor = Mlp::Create({obs, hidden, action, Activation::kTanh, std::sqrt(2.0), 0.01}, seed);
    if (!actor.ok()) return actor.status();
    auto critic = Mlp::Create({state, hidden, 1, Activation::kTanh, std::sqrt(2.0), 1.0},
                              SplitMix64(seed));
    if (!critic.ok()) return critic.status();
    const int actor_params = actor->num_parameters() + action;
    const int critic_params = critic->num_parameters();
    trainer->learners_.push_back(std::make_unique<AgentLearner>(AgentLearner{
        *std::move(actor), Eigen::VectorXd::Constant(action, options.initial_log_std),
        *std::move(critic), RunningNormalizer(obs), RunningNormalizer(state),
        RunningNormalizer(1, 1e12), Adam(actor_params, adam), Adam(critic_params, adam)}));
  }
  for (int w = 0; w < std::min(options.threads, options.episodes_per_update); ++w) {
    auto env = SwarmEnv::Create(config);
    if (!env.ok()) return env.status();
    trainer->envs_.push_back(*std::move(env));
  }
  return trainer;
}

int MappoTrainer::total_updates() const {
  const int64_t per_update = int64_t{options_.episodes_per_update} * config_.max_steps;
  return static_cast<int>((options_.total_steps + per_update - 1) / per_update);
}

absl::Status MappoTrainer::CollectEpisode(SwarmEnv& env, int64_t episode_index,
                                          EpisodeBuffer& out) const {
  const int n = config_.num_agents;
  const int horizon = config_.max_steps;
  const uint64_t seed = EpisodeSeed(options_.seed, episode_index);
  auto observations = env.Reset(seed);
  if (!observations.ok()) return observations.status();
  std::mt19937_64 rng(SplitMix64(seed));
  std::normal_distribution<double> normal(0.0, 1.0);

  const int action = env.action_size();
  const bool shared = options_.share_parameters;
  out.observations.assign(n, Eigen::MatrixXd(env.observation_size(), horizon));
  out.actions.assign(n, Eigen::MatrixXd(action, horizon));
  out.log_probs.assign(n, Eigen::VectorXd(horizon));
  out.rewards.assign(n, Eigen::VectorXd(horizon));
  out.states.resize(env.state_size(), horizon + 1);
  EpisodeMetricsAccumulator metrics(config_);
  std::vector<Eigen::VectorXd> commands(n);
  Eigen::MatrixXd shared_inputs;
  Eigen::MatrixXd shared_means;
  for (int t = 0; t < horizon; ++t) {
    out.states.col(t) = env.State();
    if (shared) {
      // One network for every drone: one batched pass per step instead of N single ones.
      const AgentLearner& l = *learners_[0];
      shared_inputs.resize(l.observation_normalizer.size(), n);
      for (int i = 0; i < n; ++i) {
        shared_inputs.col(i) = SharedActorInput((*observations)[i], i, n);
      }
      shared_means = l.actor.Forward(l.observation_normalizer.Normalize(shared_inputs));
    }
    for (int i = 0; i < n; ++i) {
      const AgentLearner& l = *learners_[shared ? 0 : i];
      const Eigen::VectorXd& o = (*observations)[i];
      out.observations[i].col(t) = o;
      const Eigen::VectorXd mean = shared ? Eigen::VectorXd(shared_means.col(i))
                                          : l.actor.Predict(l.observation_normalizer.Normalize(o));
      Eigen::VectorXd a(action);
      double log_prob = 0;
      for (int d = 0; d < action; ++d) {
        const double eps = normal(rng);
        a(d) = mean(d) + std::exp(l.log_std(d)) * eps;
        log_prob += -0.5 * eps * eps - l.log_std(d) - kHalfLog2Pi;
      }
      out.actions[i].col(t) = a;
      out.log_probs[i](t) = log_prob;
      commands[i] = config_.max_speed * a;
    }
    auto step = env.Step(commands);
    if (!step.ok()) return step.status();
    for (int i = 0; i < n; ++i) out.rewards[i](t) = step->rewards[i];
    metrics.Observe(env, *step);
    *observations = std::move(step->observations);
  }
  out.states.col(horizon) = env.State();
  out.metrics = metrics.Finish();
  return absl::OkStatus();
}

struct MappoTrainer::LearnBatch {
  Eigen::MatrixXd raw_obs;        // O x B, with the drone's id when shared
  Eigen::MatrixXd actions;        // A x B
  Eigen::VectorXd old_log_probs;  // B
  Eigen::MatrixXd raw_states;     // S x B, with the drone's id when shared
  Eigen::VectorXd advantages;     // B
  Eigen::VectorXd values;         // B
  int size() const { return static_cast<int>(advantages.size()); }
};

// Forward and backward passes over column blocks of a batch (one block for a per-drone learner:
// its drones run in parallel already). The block gradients are added in block order.
class MappoTrainer::BlockPasses {
 public:
  BlockPasses(int batch, int blocks, int threads)
      : batch_(batch), blocks_(blocks), threads_(threads), edge_(blocks + 1), caches_(blocks),
        block_grads_(blocks) {
    for (int c = 0; c <= blocks; ++c) edge_[c] = static_cast<int>(int64_t{batch} * c / blocks);
  }

  // REQUIRES: x has the batch's columns. Keeps each block's cache for the next Backward.
  Eigen::MatrixXd Forward(const Mlp& net, const Eigen::MatrixXd& x) {
    Eigen::MatrixXd y(net.output_size(), batch_);
    ParallelFor(blocks_, threads_, [&](int c) {
      const int width = edge_[c + 1] - edge_[c];
      y.middleCols(edge_[c], width) = net.Forward(x.middleCols(edge_[c], width), &caches_[c]);
    });
    return y;
  }

  // The parameter gradient of the last Forward through `net`, given the output's gradient.
  Eigen::VectorXd Backward(const Mlp& net, const Eigen::MatrixXd& grad_output) {
    ParallelFor(blocks_, threads_, [&](int c) {
      const int width = edge_[c + 1] - edge_[c];
      block_grads_[c] = net.Backward(caches_[c], grad_output.middleCols(edge_[c], width));
    });
    Eigen::VectorXd sum = block_grads_[0];
    for (int c = 1; c < blocks_; ++c) sum += block_grads_[c];
    return sum;
  }

 private:
  const int batch_;
  const int blocks_;
  const int threads_;
  std::vector<int> edge_;
  std::vector<MlpCache> caches_;
  std::vector<Eigen::VectorXd> block_grads_;
};

MappoTrainer::LearnBatch MappoTrainer::GatherBatch(
    AgentLearner& l, const std::vector<int>& agents,
    const std::vector<EpisodeBuffer>& buffers) const {
  const int n = config_.num_agents;
  const int horizon = config_.max_steps;
  const int episodes = static_cast<int>(buffers.size());
  const int batch = static_cast<int>(agents.size()) * episodes * horizon;
  const int action = ActionSize(config_.spatial_dims);
  const bool shared = options_.share_parameters;
  // A shared learner's inputs carry the drone's id; a per-drone learner's are the raw ones (no
  // copy). The result is valid until the next call.
  Eigen::MatrixXd id_buffer;
  const auto with_id = [&](const Eigen::MatrixXd& x, int agent) -> const Eigen::MatrixXd& {
    if (!shared) return x;
    id_buffer = SharedActorInput(x, agent, n);
    return id_buffer;
  };
  LearnBatch out{Eigen::MatrixXd(l.observation_normalizer.size(), batch),
                 Eigen::MatrixXd(action, batch),
                 Eigen::VectorXd(batch),
                 Eigen::MatrixXd(l.state_normalizer.size(), batch),
                 Eigen::VectorXd(batch),
                 Eigen::VectorXd(batch)};
  for (size_t k = 0; k < agents.size(); ++k) {
    const int i = agents[k];
    for (int e = 0; e < episodes; ++e) {
      const EpisodeBuffer& b = buffers[e];
      const int offset = (static_cast<int>(k) * episodes + e) * horizon;
      out.raw_obs.middleCols(offset, horizon) = with_id(b.observations[i], i);
      out.actions.middleCols(offset, horizon) = b.actions[i];
      out.old_log_probs.segment(offset, horizon) = b.log_probs[i];
      const Eigen::MatrixXd& states = with_id(b.states, i);
      out.raw_states.middleCols(offset, horizon) = states.leftCols(horizon);
      // Values of every state of the episode plus the bootstrap state after truncation.
      const Eigen::MatrixXd v_norm = l.critic.Forward(l.state_normalizer.Normalize(states));
      const Eigen::MatrixXd v = l.value_normalizer.Denormalize(v_norm);
      double gae = 0;
      for (int t = horizon - 1; t >= 0; --t) {
        // Truncation is not termination: the value of the final state is bootstrapped.
        const double delta = b.rewards[i](t) + options_.gamma * v(0, t + 1) - v(0, t);
        gae = delta + options_.gamma * options_.gae_lambda * gae;
        out.advantages(offset + t) = gae;
        out.values(offset + t) = v(0, t);
      }
    }
  }
  return out;
}

void MappoTrainer::ActorEpoch(AgentLearner& l, BlockPasses& passes, const LearnBatch& data,
                              const Eigen::MatrixXd& obs, const Eigen::VectorXd& adv) const {
  const int batch = data.size();
  const int action = ActionSize(config_.spatial_dims);
  const int actor_params = l.actor.num_parameters();
  const Eigen::MatrixXd mean = passes.Forward(l.actor, obs);
  const Eigen::ArrayXd inv_var = (-2.0 * l.log_std.array()).exp();
  Eigen::MatrixXd grad_mean(action, batch);
  Eigen::VectorXd grad_log_std = Eigen::VectorXd::Zero(action);
  for (int b = 0; b < batch; ++b) {
    double log_prob = 0;
    for (int d = 0; d < action; ++d) {
      const double diff = data.actions(d, b) - mean(d, b);
      log_prob += -0.5 * diff * diff * inv_var(d) - l.log_std(d) - kHalfLog2Pi;
    }
    const double ratio = std::exp(log_prob - data.old_log_probs(b));
    const bool clipped = (adv(b) > 0 && ratio > 1 + options_.clip) ||
                         (adv(b) < 0 && ratio < 1 - options_.clip);
    const double w = clipped ? 0.0 : -ratio * adv(b) / batch;  // d loss / d log_prob
    for (int d = 0; d < action; ++d) {
      const double diff = data.actions(d, b) - mean(d, b);
      grad_mean(d, b) = w * diff * inv_var(d);
      grad_log_std(d) += w * (diff * diff * inv_var(d) - 1.0);
    }
  }
  grad_log_std.array() -= options_.entropy_coef;
  Eigen::VectorXd actor_grad(actor_params + action);
  actor_grad << passes.Backward(l.actor, grad_mean), grad_log_std;
  Eigen::VectorXd actor_theta(actor_params + action);
  actor_theta << l.actor.GetParameters(), l.log_std;
  l.actor_optimizer.Step(actor_grad, actor_theta);
  l.actor.SetParameters(actor_theta.head(actor_params));
  l.log_std = actor_theta.tail(action);
}

void MappoTrainer::CriticEpoch(AgentLearner& l, BlockPasses& passes,
                               const Eigen::MatrixXd& states,
                               const Eigen::RowVectorXd& old_values,
                               const Eigen::RowVectorXd& targets) const {
  const int batch = static_cast<int>(states.cols());
  const Eigen::MatrixXd v = passes.Forward(l.critic, states);
  Eigen::MatrixXd grad_v(1, batch);
  for (int b = 0; b < batch; ++b) {
    const double change = v(0, b) - old_values(b);
    const double clipped_v =
        old_values(b) + std::clamp(change, -options_.value_clip, options_.value_clip);
    const double err = v(0, b) - targets(b);
    const double err_clipped = clipped_v - targets(b);
    double g;
    if (err * err >= err_clipped * err_clipped) {
      g = err;
    } else {
      g = std::abs(change) < options_.value_clip ? err_clipped : 0.0;
    }
    grad_v(0, b) = g / batch;
  }
  Eigen::VectorXd critic_theta = l.critic.GetParameters();
  l.critic_optimizer.Step(passes.Backward(l.critic, grad_v), critic_theta);
  l.critic.SetParameters(critic_theta);
}

void MappoTrainer::LearnFrom(AgentLearner& l, const std::vector<int>& agents,
                             const std::vector<EpisodeBuffer>& buffers, double lr) const {
  l.actor_optimizer.set_learning_rate(lr);
  l.critic_optimizer.set_learning_rate(lr);
  const LearnBatch data = GatherBatch(l, agents, buffers);
  const Eigen::VectorXd returns = data.advantages + data.values;
  l.value_normalizer.Update(returns.transpose());
  const Eigen::RowVectorXd targets = l.value_normalizer.Normalize(returns.transpose());
  const Eigen::RowVectorXd old_values = l.value_normalizer.Normalize(data.values.transpose());
  const double adv_mean = data.advantages.mean();
  const double adv_std =
      std::sqrt((data.advantages.array() - adv_mean).square().mean()) + 1e-8;
  const Eigen::VectorXd adv = (data.advantages.array() - adv_mean) / adv_std;

  const Eigen::MatrixXd obs = l.observation_normalizer.Normalize(data.raw_obs);
  const Eigen::MatrixXd states = l.state_normalizer.Normalize(data.raw_states);
  const bool shared = options_.share_parameters;
  BlockPasses passes(data.size(), shared ? kSharedBlocks : 1, shared ? options_.threads : 1);
  for (int epoch = 0; epoch < options_.epochs; ++epoch) {
    ActorEpoch(l, passes, data, obs, adv);
    CriticEpoch(l, passes, states, old_values, targets);
  }
  // Normalisers follow the data only after the update, so that the update saw the same inputs
  // the actions were sampled from.
  l.observation_normalizer.Update(data.raw_obs);
  l.state_normalizer.Update(data.raw_states);
}

absl::Status MappoTrainer::CollectEpisodes(std::vector<EpisodeBuffer>& buffers) {
  // Rollouts: worker w owns envs_[w] and plays episodes w, w + W, ...
  const int episodes = static_cast<int>(buffers.size());
  std::vector<absl::Status> statuses(episodes);
  const int workers = static_cast<int>(envs_.size());
  ParallelFor(workers, workers, [&](int w) {
    for (int e = w; e < episodes; e += workers) {
      statuses[e] = CollectEpisode(*envs_[w], episodes_ + e, buffers[e]);
    }
  });
  for (const auto& s : statuses) {
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

void MappoTrainer::Summarize(const std::vector<EpisodeBuffer>& buffers,
                             TrainingProgress& p) const {
  const int n = config_.num_agents;
  const int episodes = static_cast<int>(buffers.size());
  for (const EpisodeBuffer& b : buffers) {
    p.mean_episode_return += b.metrics.total_reward / n;
    p.mean_formation_error += b.metrics.mean_formation_error;
    p.steady_formation_error += b.metrics.steady_formation_error;
    p.collision_free_fraction += b.metrics.collisions == 0 ? 1.0 : 0.0;
  }
  p.mean_episode_return /= episodes;
  p.mean_formation_error /= episodes;
  p.steady_formation_error /= episodes;
  p.collision_free_fraction /= episodes;
  for (const auto& l : learners_) {
    p.policy_std += l->log_std.array().exp().mean() / static_cast<double>(learners_.size());
  }
}

absl::StatusOr<TrainingProgress> MappoTrainer::Update() {
  const auto started = std::chrono::steady_clock::now();
  const int n = config_.num_agents;
  const int episodes = options_.episodes_per_update;
  const int batch = episodes * config_.max_steps;
  std::vector<EpisodeBuffer> buffers(episodes);
  if (auto s = CollectEpisodes(buffers); !s.ok()) return s;

  const double progress = static_cast<double>(update_) / std::max(1, total_updates());
  const double lr = options_.learning_rate *
                    (1.0 - (1.0 - options_.final_learning_rate_fraction) * progress);

  // Each learner learns from its drones' samples: its own drone's, or every drone's when shared.
  const int learners = static_cast<int>(learners_.size());
  ParallelFor(learners, options_.threads, [&](int k) {
    std::vector<int> agents;
    if (options_.share_parameters) {
      for (int i = 0; i < n; ++i) agents.push_back(i);
    } else {
      agents.push_back(k);
    }
    LearnFrom(*learners_[k], agents, buffers, lr);
  });

  TrainingProgress p;
  Summarize(buffers, p);
  ++update_;
  episodes_ += episodes;
  steps_ += batch;
  elapsed_seconds_ +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  p.update = update_;
  p.total_updates = total_updates();
  p.steps = steps_;
  p.elapsed_seconds = elapsed_seconds_;
  p.steps_per_second = steps_ / std::max(elapsed_seconds_, 1e-9);
  return p;
}

absl::Status MappoTrainer::Train(const std::function<void(const TrainingProgress&)>& on_update) {
  while (update_ < total_updates()) {
    auto p = Update();
    if (!p.ok()) return p.status();
    if (on_update) on_update(*p);
  }
  return absl::OkStatus();
}

absl::StatusOr<TrainingProgress> MappoTrainer::RunUpdates(int count) {
  TrainingProgress last;
  for (int k = 0; k < count; ++k) {
    auto p = Update();
    if (!p.ok()) return p.status();
    last = *p;
  }
  return last;
}

MappoPolicy MappoTrainer::Policy() const {
  std::vector<Actor> actors;
  for (const auto& l : learners_) {
    actors.push_back(Actor{l->observation_normalizer, l->actor, l->log_std});
  }
  return MappoPolicy(std::move(actors), config_.max_speed,
                     PolicyLayout{config_.num_agents, config_.spatial_dims,
                                  options_.share_parameters});
}

}  // namespace tif::sim
