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
  if (c.spatial_dims != 2 && c.spatial_dims != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("spatial_dims is ", c.spatial_dims, ", expected 2 or 3"));
  }
  if (c.spatial_dims == 3 && !(c.min_altitude <= c.max_altitude)) {
    return absl::InvalidArgumentError(absl::StrCat("min_altitude ", c.min_altitude,
                                                   " is above max_altitude ", c.max_altitude));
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

WorldVector SwarmEnv::Reference() const {
  const double travelled =
      std::min(config_.cruise_speed * config_.dt * std::max(step_, 0), mission_length_);
  return start_ + direction_ * travelled;
}

WorldVector SwarmEnv::Slot(int i, const WorldVector& reference) const {
  const Eigen::Vector2d offset = FormationToWorld(offsets_[i], heading_);
  return reference + WorldVector(offset.x(), offset.y(), 0.0);
}

std::vector<WorldVector> SwarmEnv::Slots() const {
  const WorldVector ref = Reference();
  std::vector<WorldVector> slots(num_agents());
  for (int i = 0; i < num_agents(); ++i) slots[i] = Slot(i, ref);
  return slots;
}

void SwarmEnv::SetMission(const WorldVector& start, const WorldVector& endpoint) {
  start_ = start;
  endpoint_ = endpoint;
  mission_length_ = (endpoint - start).norm();
  direction_ = mission_length_ > 0 ? WorldVector((endpoint - start) / mission_length_)
                                   : WorldVector::UnitX();
  const Eigen::Vector2d horizontal = (endpoint - start).head<2>();
  const double length = horizontal.norm();
  heading_ = length > 0 ? Eigen::Vector2d(horizontal / length) : Eigen::Vector2d::UnitX();
}

void SwarmEnv::DrawMission(std::mt19937_64& rng, std::uniform_real_distribution<double>& unit) {
  const bool in_space = spatial_dims() == 3;
  // The draws of the 2D mode come first and in the same order in 3D, so that the plane's
  // episodes stay what they were before there was a 3D mode.
  const double sx = config_.world_extent * (2 * unit(rng) - 1);
  const double sy = config_.world_extent * (2 * unit(rng) - 1);
  const double angle = 2 * std::numbers::pi * unit(rng);
  const Eigen::Vector2d heading(std::cos(angle), std::sin(angle));
  const double length = config_.endpoint_min_distance +
                        (config_.endpoint_max_distance - config_.endpoint_min_distance) * unit(rng);
  double start_altitude = 0, end_altitude = 0;
  if (in_space) {
    const double span = config_.max_altitude - config_.min_altitude;
    start_altitude = config_.min_altitude + span * unit(rng);
    end_altitude = config_.min_altitude + span * unit(rng);
  }
  const WorldVector start(sx, sy, start_altitude);
  SetMission(start, WorldVector(sx + heading.x() * length, sy + heading.y() * length,
                                end_altitude));
  heading_ = heading;  // exactly the drawn one, not renormalised from the endpoint
  if (!in_space) {
    direction_ = WorldVector(heading.x(), heading.y(), 0.0);
    mission_length_ = length;
  }
}

absl::Status SwarmEnv::PlaceDrones(std::mt19937_64& rng,
                                   std::uniform_real_distribution<double>& unit) {
  // Each drone starts at rest near its own slot (uniform in a square, 3D: a cube, of half-width
  // start_spread around it), at least min_start_separation from the others: formation recovery
  // from perturbed positions, without forcing paths to cross.
  const int n = num_agents();
  const bool in_space = spatial_dims() == 3;
  const double half_width = config_.start_spread;
  positions_.clear();
  for (int i = 0; i < n; ++i) {
    const WorldVector slot = Slot(i, start_);
    WorldVector candidate;
    bool placed = false;
    // Rejection sampling with a bounded number of tries, so a pathological config fails loudly.
    for (int attempt = 0; attempt < 10000 && !placed; ++attempt) {
      // y before x: the order the plane's episodes have always been drawn in (GCC evaluated
      // the arguments of the former Vector2d(x draw, y draw) right to left).
      const double uy = 2 * unit(rng) - 1;
      const double ux = 2 * unit(rng) - 1;
      const double uz = in_space ? 2 * unit(rng) - 1 : 0.0;
      candidate = slot + half_width * WorldVector(ux, uy, uz);
      placed = std::all_of(positions_.begin(), positions_.end(), [&](const WorldVector& p) {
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
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Eigen::VectorXd>> SwarmEnv::Reset(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  DrawMission(rng, unit);
  step_ = 0;
  if (auto s = PlaceDrones(rng, unit); !s.ok()) return s;
  velocities_.assign(num_agents(), WorldVector::Zero());
  channel_->Reset(num_agents(), seed ^ kChannelSeedSalt);
  sensor_rng_.seed(seed ^ 0x5e5503a1d0c4b7f1ULL);

  std::vector<Eigen::VectorXd> observations;
  if (auto s = Communicate(observations); !s.ok()) return s;
  RecordFormationErrors();
  return observations;
}

absl::StatusOr<std::vector<Eigen::VectorXd>> SwarmEnv::SetStateForTest(
    const std::vector<WorldVector>& positions, const std::vector<WorldVector>& velocities,
    const WorldVector& start, const WorldVector& endpoint, int step) {
  if (static_cast<int>(positions.size()) != num_agents() ||
      static_cast<int>(velocities.size()) != num_agents()) {
    return absl::InvalidArgumentError("expected one position and one velocity per drone");
  }
  if (spatial_dims() == 2) {
    const auto off_plane = [](const WorldVector& v) { return v.z() != 0; };
    if (std::any_of(positions.begin(), positions.end(), off_plane) ||
        std::any_of(velocities.begin(), velocities.end(), off_plane) || off_plane(start) ||
        off_plane(endpoint)) {
      return absl::InvalidArgumentError("a 2D swarm lives in the plane z = 0");
    }
  }
  positions_ = positions;
  velocities_ = velocities;
  SetMission(start, endpoint);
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
  const int d = spatial_dims();
  std::vector<Eigen::VectorXd> broadcast(n, Eigen::VectorXd(message_size()));
  for (int j = 0; j < n; ++j) broadcast[j] << positions_[j].head(d), velocities_[j].head(d);
  if (config_.sensor_position_noise > 0 || config_.sensor_velocity_noise > 0) {
    std::normal_distribution<double> normal(0.0, 1.0);
    for (int j = 0; j < n; ++j) {
      for (int c = 0; c < d; ++c) {
        broadcast[j](c) += config_.sensor_position_noise * normal(sensor_rng_);
      }
      for (int c = d; c < 2 * d; ++c) {
        broadcast[j](c) += config_.sensor_velocity_noise * normal(sensor_rng_);
      }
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
  const int d = spatial_dims();
  const WorldVector slot = Slot(i, Reference());
  Eigen::VectorXd obs(observation_size());
  obs.segment(0, d) = positions_[i].head(d);
  obs.segment(d, d) = velocities_[i].head(d);
  obs.segment(2 * d, d) = (slot - positions_[i]).head(d);
  obs.segment(3 * d, d) = (endpoint_ - positions_[i]).head(d);
  int m = 0;
  for (int j = 0; j < n; ++j) {
    if (j == i) continue;
    const Eigen::VectorXd& payload = inbox.messages[j].payload;
    obs.segment(4 * d + d * m, d) = payload.head(d) - positions_[i].head(d);
    ++m;
  }
  return obs;
}

RewardTerms SwarmEnv::ComputeReward(int i, double previous_error, const WorldVector& command,
                                    const std::vector<WorldVector>& slots) const {
  const int n = num_agents();
  RewardTerms t;
  const WorldVector to_slot = slots[i] - positions_[i];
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
    const WorldVector actual = positions_[i] - positions_[j];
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
    if (actions[i].size() != action_size()) {
      return absl::InvalidArgumentError(absl::StrCat("action of drone ", i, " has ",
                                                     actions[i].size(), " values, expected ",
                                                     action_size()));
    }
    if (!actions[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("action of drone ", i, " is not finite"));
    }
  }
  std::vector<double> previous_error(n);
  for (int i = 0; i < n; ++i) previous_error[i] = infos_[i].formation_error;

  std::vector<WorldVector> commands(n);
  for (int i = 0; i < n; ++i) {
    WorldVector cmd = WorldVector::Zero();
    cmd.head(spatial_dims()) = actions[i];
    const double speed = cmd.norm();
    if (speed > config_.max_speed) cmd *= config_.max_speed / speed;
    commands[i] = cmd;
    const WorldVector change = cmd - velocities_[i];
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
  const int d = spatial_dims();
  const WorldVector ref = Reference();
  const auto slots = Slots();
  Eigen::VectorXd s(state_size());
  for (int j = 0; j < n; ++j) {
    s.segment(3 * d * j, d) = (positions_[j] - ref).head(d);
    s.segment(3 * d * j + d, d) = velocities_[j].head(d);
    s.segment(3 * d * j + 2 * d, d) = (slots[j] - positions_[j]).head(d);
  }
  s.segment(3 * d * n, d) = (endpoint_ - ref).head(d);
  s(3 * d * n + d) = static_cast<double>(step_) / config_.max_steps;
  return s;
}

}  // namespace tif::sim
