#include "sim/swarm_env.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace tif::sim {
namespace {

// Mixes the episode seed into an independent stream for the channel.
constexpr uint64_t kChannelSeedSalt = 0x9E3779B97F4A7C15ull;

}  // namespace

absl::Status ValidateConfig(const SwarmConfig& c) {
  if (c.num_agents < 2 || c.num_agents > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_agents is ", c.num_agents, ", expected 2..64"));
  }
  if (!(c.dt > 0) || !(c.max_speed > 0) || !(c.spacing > 0) || c.max_steps <= 0) {
    return absl::InvalidArgumentError("dt, max_speed, spacing and max_steps must be positive");
  }
  if (!(c.wing_half_angle_deg > 0 && c.wing_half_angle_deg < 90)) {
    return absl::InvalidArgumentError(absl::StrCat("wing_half_angle_deg is ",
                                                   c.wing_half_angle_deg, ", expected (0, 90)"));
  }
  if (!(c.endpoint_min_distance > 0) || c.endpoint_max_distance < c.endpoint_min_distance) {
    return absl::InvalidArgumentError("expected 0 < endpoint_min_distance <= endpoint_max_distance");
  }
  if (!(c.start_spread > 0) || c.min_start_separation < 0 ||
      !(c.cruise_speed >= 0 && c.cruise_speed < c.max_speed)) {
    return absl::InvalidArgumentError(
        "expected start_spread > 0, min_start_separation >= 0, 0 <= cruise_speed < max_speed");
  }
  if (!(c.sensor_position_noise >= 0) || !(c.sensor_velocity_noise >= 0) ||
      !(c.max_acceleration >= 0)) {
    return absl::InvalidArgumentError(
        "expected sensor_position_noise, sensor_velocity_noise and max_acceleration >= 0");
  }
  return absl::OkStatus();
}

SwarmEnv::SwarmEnv(const SwarmConfig& config, std::unique_ptr<Channel> channel)
    : config_(config),
      channel_(std::move(channel)),
      offsets_(VFormationOffsets(config.num_agents, config.spacing,
                                 config.wing_half_angle_deg * std::numbers::pi / 180.0)) {}

absl::StatusOr<std::unique_ptr<SwarmEnv>> SwarmEnv::Create(const SwarmConfig& config,
                                                           std::unique_ptr<Channel> channel) {
  if (auto s = ValidateConfig(config); !s.ok()) return s;
  if (channel == nullptr) channel = std::make_unique<CleanChannel>();
  return std::unique_ptr<SwarmEnv>(new SwarmEnv(config, std::move(channel)));
}

std::vector<std::string> SwarmEnv::agents() const {
  std::vector<std::string> names;
  for (int i = 0; i < num_agents(); ++i) names.push_back(absl::StrCat("drone_", i));
  return names;
}

Eigen::Vector2d SwarmEnv::Reference() const {
  const double travelled =
      std::min(config_.cruise_speed * config_.dt * std::max(step_, 0), mission_length_);
  return start_ + heading_ * travelled;
}

std::vector<Eigen::Vector2d> SwarmEnv::Slots() const {
  const Eigen::Vector2d ref = Reference();
  std::vector<Eigen::Vector2d> slots(num_agents());
  for (int i = 0; i < num_agents(); ++i) slots[i] = ref + FormationToWorld(offsets_[i], heading_);
  return slots;
}

absl::StatusOr<std::vector<Eigen::VectorXd>> SwarmEnv::Reset(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int n = num_agents();
  start_ = {config_.world_extent * (2 * unit(rng) - 1), config_.world_extent * (2 * unit(rng) - 1)};
  const double angle = 2 * std::numbers::pi * unit(rng);
  heading_ = {std::cos(angle), std::sin(angle)};
  mission_length_ = config_.endpoint_min_distance +
                    (config_.endpoint_max_distance - config_.endpoint_min_distance) * unit(rng);
  endpoint_ = start_ + heading_ * mission_length_;
  step_ = 0;

  // Each drone starts at rest near its own slot (uniform in a square of half-width start_spread
  // around it), at least min_start_separation from the others: formation recovery from perturbed
  // positions, without forcing paths to cross.
  const double half_width = config_.start_spread;
  positions_.clear();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d slot = start_ + FormationToWorld(offsets_[i], heading_);
    Eigen::Vector2d candidate;
    bool placed = false;
    // Rejection sampling with a bounded number of tries, so a pathological config fails loudly.
    for (int attempt = 0; attempt < 10000 && !placed; ++attempt) {
      candidate = slot + half_width * Eigen::Vector2d(2 * unit(rng) - 1, 2 * unit(rng) - 1);
      placed = std::all_of(positions_.begin(), positions_.end(), [&](const Eigen::Vector2d& p) {
        return (p - candidate).norm() >= config_.min_start_separation;
      });
    }
    if (!placed) {
      return absl::InvalidArgumentError(absl::StrCat(
          "cannot place drone ", i, " ", config_.min_start_separation,
          " m from the others within ", half_width, " m of its slot: lower min_start_separation"));
    }
    positions_.push_back(candidate);
  }
  velocities_.assign(n, Eigen::Vector2d::Zero());
  channel_->Reset(n, seed ^ kChannelSeedSalt);
  sensor_rng_.seed(seed ^ 0x5e5503a1d0c4b7f1ULL);

  std::vector<Eigen::VectorXd> observations;
  if (auto s = Communicate(observations); !s.ok()) return s;
  RecordFormationErrors();
  return observations;
}

absl::StatusOr<std::vector<Eigen::VectorXd>> SwarmEnv::SetStateForTest(
    const std::vector<Eigen::Vector2d>& positions, const std::vector<Eigen::Vector2d>& velocities,
    const Eigen::Vector2d& start, const Eigen::Vector2d& endpoint, int step) {
  if (static_cast<int>(positions.size()) != num_agents() ||
      static_cast<int>(velocities.size()) != num_agents()) {
    return absl::InvalidArgumentError("expected one position and one velocity per drone");
  }
  positions_ = positions;
  velocities_ = velocities;
  start_ = start;
  endpoint_ = endpoint;
  mission_length_ = (endpoint - start).norm();
  heading_ = mission_length_ > 0 ? Eigen::Vector2d((endpoint - start) / mission_length_)
                                 : Eigen::Vector2d::UnitX();
  step_ = step;
  std::vector<Eigen::VectorXd> observations;
  if (auto s = Communicate(observations); !s.ok()) return s;
  RecordFormationErrors();
  return observations;
}

void SwarmEnv::RecordFormationErrors() {
  const auto slots = Slots();
  for (int i = 0; i < num_agents(); ++i) {
    infos_[i].formation_error = (slots[i] - positions_[i]).norm();
  }
}

absl::Status SwarmEnv::Communicate(std::vector<Eigen::VectorXd>& observations) {
  const int n = num_agents();
  std::vector<Eigen::VectorXd> broadcast(n, Eigen::VectorXd(kMessageSize));
  for (int j = 0; j < n; ++j) broadcast[j] << positions_[j], velocities_[j];
  if (config_.sensor_position_noise > 0 || config_.sensor_velocity_noise > 0) {
    std::normal_distribution<double> normal(0.0, 1.0);
    for (int j = 0; j < n; ++j) {
      for (int c = 0; c < 2; ++c) broadcast[j](c) += config_.sensor_position_noise * normal(sensor_rng_);
      for (int c = 2; c < 4; ++c) broadcast[j](c) += config_.sensor_velocity_noise * normal(sensor_rng_);
    }
  }
  infos_.resize(n);
  observations.resize(n);
  std::vector<Inbox> inboxes(n);
  for (int i = 0; i < n; ++i) {
    inboxes[i].messages.resize(n);
    for (int j = 0; j < n; ++j) {
      inboxes[i].messages[j] = (j == i) ? ReceivedMessage{broadcast[i], false}
                                        : channel_->Deliver(step_, j, i, broadcast);
    }
  }
  if (filter_ != nullptr) {
    if (auto s = filter_->Filter(step_, inboxes); !s.ok()) return s;
    for (const Inbox& inbox : inboxes) {
      if (static_cast<int>(inbox.messages.size()) != n) {
        return absl::InternalError("the inbox filter changed the number of messages");
      }
    }
  }
  for (int i = 0; i < n; ++i) {
    infos_[i].inbox = std::move(inboxes[i]);
    observations[i] = Observe(i, infos_[i].inbox);
  }
  return absl::OkStatus();
}

Eigen::VectorXd SwarmEnv::Observe(int i, const Inbox& inbox) const {
  const int n = num_agents();
  const Eigen::Vector2d slot = Reference() + FormationToWorld(offsets_[i], heading_);
  Eigen::VectorXd obs(observation_size());
  obs.segment<2>(0) = positions_[i];
  obs.segment<2>(2) = velocities_[i];
  obs.segment<2>(4) = slot - positions_[i];
  obs.segment<2>(6) = endpoint_ - positions_[i];
  int m = 0;
  for (int j = 0; j < n; ++j) {
    if (j == i) continue;
    const Eigen::VectorXd& payload = inbox.messages[j].payload;
    obs.segment<2>(8 + 2 * m) = payload.head<2>() - positions_[i];
    ++m;
  }
  return obs;
}

RewardTerms SwarmEnv::ComputeReward(int i, double previous_error, const Eigen::Vector2d& command,
                                    const std::vector<Eigen::Vector2d>& slots) const {
  const int n = num_agents();
  RewardTerms t;
  const Eigen::Vector2d to_slot = slots[i] - positions_[i];
  const double error = to_slot.norm();
  t.target = (previous_error - error) / (config_.max_speed * config_.dt);
  if (error > 1e-9) {
    t.alignment = velocities_[i].dot(to_slot / error) / config_.max_speed *
                  std::min(1.0, error / config_.alignment_radius);
  }
  double cohesion = 0;
  double closest = std::numeric_limits<double>::infinity();
  for (int j = 0; j < n; ++j) {
    if (j == i) continue;
    const Eigen::Vector2d actual = positions_[i] - positions_[j];
    cohesion += (actual - (slots[i] - slots[j])).norm();
    closest = std::min(closest, actual.norm());
  }
  t.cohesion = -std::min(2.0, cohesion / (n - 1) / config_.spacing);
  t.collision = closest < config_.safety_distance ? -(1.0 - closest / config_.safety_distance) : 0.0;
  t.control = -command.squaredNorm() / (config_.max_speed * config_.max_speed);
  return t;
}

absl::StatusOr<StepResult> SwarmEnv::Step(const std::vector<Eigen::VectorXd>& actions) {
  const int n = num_agents();
  if (step_ < 0) return absl::FailedPreconditionError("Step called before Reset");
  if (step_ >= config_.max_steps) {
    return absl::FailedPreconditionError(
        absl::StrCat("episode already truncated at step ", step_, "; call Reset"));
  }
  if (static_cast<int>(actions.size()) != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("got ", actions.size(), " actions, expected one per drone (", n, ")"));
  }
  for (int i = 0; i < n; ++i) {
    if (actions[i].size() != kActionSize) {
      return absl::InvalidArgumentError(absl::StrCat("action of drone ", i, " has ",
                                                     actions[i].size(), " values, expected 2"));
    }
    if (!actions[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("action of drone ", i, " is not finite"));
    }
  }
  std::vector<double> previous_error(n);
  for (int i = 0; i < n; ++i) previous_error[i] = infos_[i].formation_error;

  std::vector<Eigen::Vector2d> commands(n);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector2d cmd = actions[i];
    const double speed = cmd.norm();
    if (speed > config_.max_speed) cmd *= config_.max_speed / speed;
    commands[i] = cmd;
    const Eigen::Vector2d change = cmd - velocities_[i];
    const double max_change = config_.max_acceleration * config_.dt;
    if (config_.max_acceleration > 0 && change.norm() > max_change) {
      velocities_[i] += change * (max_change / change.norm());
    } else {
      velocities_[i] = cmd;  // exactly the command, bit for bit (not v + (cmd - v))
    }
    positions_[i] += velocities_[i] * config_.dt;
  }
  ++step_;

  StepResult result;
  if (auto s = Communicate(result.observations); !s.ok()) return s;
  const auto slots = Slots();
  result.rewards.resize(n);
  result.terminations.assign(n, false);
  result.truncations.assign(n, step_ >= config_.max_steps);
  const RewardWeights& w = config_.weights;
  for (int i = 0; i < n; ++i) {
    AgentInfo& info = infos_[i];
    info.terms = ComputeReward(i, previous_error[i], commands[i], slots);
    info.formation_error = (slots[i] - positions_[i]).norm();
    result.rewards[i] = w.target * info.terms.target + w.alignment * info.terms.alignment +
                        w.cohesion * info.terms.cohesion + w.collision * info.terms.collision +
                        w.control * info.terms.control;
  }
  result.infos = infos_;
  return result;
}

Eigen::VectorXd SwarmEnv::State() const {
  const int n = num_agents();
  const Eigen::Vector2d ref = Reference();
  const auto slots = Slots();
  Eigen::VectorXd s(state_size());
  for (int j = 0; j < n; ++j) {
    s.segment<2>(6 * j) = positions_[j] - ref;
    s.segment<2>(6 * j + 2) = velocities_[j];
    s.segment<2>(6 * j + 4) = slots[j] - positions_[j];
  }
  s.segment<2>(6 * n) = endpoint_ - ref;
  s(6 * n + 2) = static_cast<double>(step_) / config_.max_steps;
  return s;
}

}  // namespace tif::sim
