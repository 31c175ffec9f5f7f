// A swarm of N drones flying a V formation toward a mission endpoint, in the plane (2D) or in
// space (3D, spatial_dims 3), in the style of PettingZoo's ParallelEnv: Reset(seed) ->
// observations; Step(actions) -> observations, rewards, terminations, truncations, infos, all
// per agent. Below, d is the number of spatial dimensions (2 or 3).
//
// Dynamics. Each step drone i applies its commanded velocity (d values), scaled down to at most
// max_speed in norm, for dt seconds: v <- clip(cmd), p <- p + v * dt. With max_acceleration the
// velocity moves toward clip(cmd) by at most max_acceleration * dt; with sensor noise the
// broadcast state is noisy (SwarmConfig).
//
// Mission. On reset a mission start S is drawn uniformly in [-world_extent, world_extent]^2, a
// heading uniformly on the circle and an endpoint E at a horizontal distance uniform in
// [endpoint_min_distance, endpoint_max_distance] along it. In 3D, S and E also get altitudes
// drawn uniformly in [min_altitude, max_altitude] (the commanded altitude changes along the
// mission). A virtual formation reference moves from S toward E at cruise_speed and stops at E.
// Drone i's slot is reference + R(heading) * o_i, with o_i the V-formation offsets (formation.h):
// the V lies in the horizontal plane at the reference's altitude. Drones start at rest, each
// uniformly in a square (3D: cube) of half-width start_spread around its own slot, at least
// min_start_separation apart, so normal operation has a convergence phase and real variance.
// The 2D mode is the 3D mode's plane z = 0, draw for draw: its episodes do not depend on 3D.
//
// Messages (what each drone broadcasts every step, layout fixed): [position, velocity], that is
// [x, y, vx, vy] in 2D and [x, y, z, vx, vy, vz] in 3D.
//
// Observation of drone i, size 4 d + d (N - 1) (the paper's section 4.1):
//   [0, d)     own absolute position
//   [d, 2d)    own velocity
//   [2d, 3d)   slot_i - p_i: relative position of the formation slot
//   [3d, 4d)   E - p_i: relative position of the mission endpoint
//   [4d + d m, 4d + d (m + 1))  received position of the m-th peer minus p_i, peers in increasing
//           id order skipping i. Only this block comes from messages (through the channel).
//
// Global state for the centralised critics, size 3 d N + d + 1 (positions relative to the
// formation reference so the critics never see absolute coordinates):
//   [3dj, 3dj + 3d)  for every drone j: p_j - ref, v_j, slot_j - p_j
//   [3dN, 3dN + d)   E - ref;   [3dN + d]  step / max_steps
//
// Reward of drone i after a step (the paper's section 4.2.4), each term recorded in the infos:
//   target      (e_prev - e) / (max_speed * dt),  e = |slot_i - p_i|: potential-based shaping,
//               in about [-1.5, 1.5]
//   alignment   (v_i . u / max_speed) * min(1, e / alignment_radius), u the unit vector to the
//               slot: fly toward the slot while far from it, and no jitter once on it
//   cohesion    -min(2, mean_j |(p_i - p_j) - (slot_i - slot_j)| / spacing): relative-position
//               error to the other drones
//   collision   -(1 - d / safety_distance) when the closest other drone is at d < safety_distance,
//               else 0: zero in normal flight, bounded in [-1, 0], and graded so that the
//               policy learns which way is away
//   control     -(|cmd_i| / max_speed)^2 on the applied command
//   r = w_target * target + w_alignment * alignment + w_cohesion * cohesion
//       + w_collision * collision + w_control * control,   with w_collision = 5.0.
// Episodes never terminate early; they are truncated at max_steps.
#ifndef TIF_SIM_SWARM_ENV_H_
#define TIF_SIM_SWARM_ENV_H_

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "sim/channel.h"
#include "sim/formation.h"

namespace tif::sim {

struct RewardWeights {
  double target = 1.0;
  double alignment = 0.2;
  double cohesion = 0.5;
  double collision = 5.0;
  double control = 0.05;
};

struct SwarmConfig {
  int num_agents = 3;
  int spatial_dims = 2;         // 2: the plane; 3: altitude and vertical velocity too
  double dt = 0.1;              // s
  double max_speed = 2.0;       // m/s
  int max_steps = 200;
  double spacing = 2.0;         // m between adjacent slots on a wing
  double wing_half_angle_deg = 35.0;
  double cruise_speed = 1.0;    // m/s of the formation reference
  double endpoint_min_distance = 12.0;  // m from S
  double endpoint_max_distance = 30.0;
  double world_extent = 50.0;   // S is drawn in [-extent, extent]^2
  double min_altitude = 15.0;   // m, 3D only: the altitudes of S and E are drawn in this range
  double max_altitude = 25.0;
  double start_spread = 1.2;    // m, half-width of each drone's start square around its slot
  double min_start_separation = 1.0;
  double safety_distance = 1.0;     // collision penalty inside this distance
  double collision_distance = 0.3;  // counted as a collision in the metrics
  double alignment_radius = 0.5;
  RewardWeights weights;
  // Realism (off by default; Realistic() turns it on). Sensor noise: every broadcast carries the
  // sender's position and velocity plus independent Gaussian noise of these standard deviations
  // (the policy's own observation stays exact). Acceleration limit: the velocity moves toward
  // the command by at most max_acceleration * dt per step (0: the command is applied at once).
  double sensor_position_noise = 0;  // m
  double sensor_velocity_noise = 0;  // m/s
  double max_acceleration = 0;       // m/s^2
};

// The realism switch: sensor noise of 0.05 m and 0.05 m/s (a good RTK-GNSS and velocity
// estimate) and accelerations up to 4 m/s^2 (a small quadrotor's comfortable envelope).
inline SwarmConfig Realistic(SwarmConfig config) {
  config.sensor_position_noise = 0.05;
  config.sensor_velocity_noise = 0.05;
  config.max_acceleration = 4.0;
  return config;
}

absl::Status ValidateConfig(const SwarmConfig& config);

// Sizes of the layouts above for d = spatial_dims.
inline int MessageSize(int spatial_dims = 2) { return 2 * spatial_dims; }  // [p, v]
inline int ActionSize(int spatial_dims = 2) { return spatial_dims; }       // commanded velocity
inline int ObservationSize(int num_agents, int spatial_dims = 2) {
  return 4 * spatial_dims + spatial_dims * (num_agents - 1);
}
inline int StateSize(int num_agents, int spatial_dims = 2) {
  return 3 * spatial_dims * num_agents + spatial_dims + 1;
}

// World-frame vectors of the environment. In 2D the z component is always 0.
using WorldVector = Eigen::Vector3d;

struct RewardTerms {
  double target = 0, alignment = 0, cohesion = 0, collision = 0, control = 0;
};

struct AgentInfo {
  RewardTerms terms;
  double formation_error = 0;  // |slot_i - p_i| after the step
  Inbox inbox;                 // what the drone received this step (after any filter)
};

struct StepResult {
  std::vector<Eigen::VectorXd> observations;
  std::vector<double> rewards;
  std::vector<bool> terminations;
  std::vector<bool> truncations;
  std::vector<AgentInfo> infos;
};

// Placed between the channel and the observations: may rewrite what the drones received (the
// trust filter), and marks the messages it judged untrusted with `flagged`. Called once per step
// with every receiver's inbox (inboxes[i] is drone i's), step 0 (reset) included, so that a
// remote filter can serve a whole swarm step in one request. It must not change the number of
// messages or the ground-truth labels.
class InboxFilter {
 public:
  virtual ~InboxFilter() = default;
  virtual absl::Status Filter(int step, std::vector<Inbox>& inboxes) = 0;
};

// Not thread-safe; one instance per rollout worker.
class SwarmEnv {
 public:
  // INVALID_ARGUMENT when the config is out of range. A null channel means CleanChannel.
  static absl::StatusOr<std::unique_ptr<SwarmEnv>> Create(const SwarmConfig& config,
                                                          std::unique_ptr<Channel> channel = {});

  const SwarmConfig& config() const { return config_; }
  int num_agents() const { return config_.num_agents; }
  std::vector<std::string> agents() const;
  int spatial_dims() const { return config_.spatial_dims; }
  int observation_size() const { return ObservationSize(config_.num_agents, spatial_dims()); }
  int state_size() const { return StateSize(config_.num_agents, spatial_dims()); }
  int action_size() const { return ActionSize(spatial_dims()); }
  int message_size() const { return MessageSize(spatial_dims()); }

  // Not owned; must outlive the env or be reset to null. Null removes the filter.
  void set_inbox_filter(InboxFilter* filter) { filter_ = filter; }
  Channel& channel() { return *channel_; }

  // Same seed, same episode, bit for bit. Returns per-agent observations (infos of step 0 are
  // available from last_infos()).
  absl::StatusOr<std::vector<Eigen::VectorXd>> Reset(uint64_t seed);
  // REQUIRES: Reset was called. INVALID_ARGUMENT for a wrong number or size of actions or
  // non-finite values; FAILED_PRECONDITION after truncation.
  absl::StatusOr<StepResult> Step(const std::vector<Eigen::VectorXd>& actions);

  Eigen::VectorXd State() const;
  const std::vector<AgentInfo>& last_infos() const { return infos_; }

  // Ground truth, for metrics and tests.
  int step() const { return step_; }
  const std::vector<WorldVector>& positions() const { return positions_; }
  const std::vector<WorldVector>& velocities() const { return velocities_; }
  std::vector<WorldVector> Slots() const;
  const WorldVector& endpoint() const { return endpoint_; }
  // The formation's horizontal heading (unit, in the x-y plane).
  const Eigen::Vector2d& heading() const { return heading_; }
  WorldVector Reference() const;

  // Test hook: places the drones and the mission, then rebuilds observations. In 2D every z
  // must be 0 (INVALID_ARGUMENT otherwise).
  absl::StatusOr<std::vector<Eigen::VectorXd>> SetStateForTest(
      const std::vector<WorldVector>& positions, const std::vector<WorldVector>& velocities,
      const WorldVector& start, const WorldVector& endpoint, int step);

 private:
  SwarmEnv(const SwarmConfig& config, std::unique_ptr<Channel> channel);

  absl::Status Communicate(std::vector<Eigen::VectorXd>& observations);
  Eigen::VectorXd Observe(int i, const Inbox& inbox) const;
  // The potential of the target term: |slot_i - p_i| at the current step.
  void RecordFormationErrors();
  RewardTerms ComputeReward(int i, double previous_error, const WorldVector& command,
                            const std::vector<WorldVector>& slots) const;
  // Sets the mission from its two ends (heading, travel direction and length).
  void SetMission(const WorldVector& start, const WorldVector& endpoint);
  // Reset's draws, in the order episodes have always drawn them: the mission, then each drone's
  // start near its slot (rejection sampling; INVALID_ARGUMENT when a drone cannot be placed).
  void DrawMission(std::mt19937_64& rng, std::uniform_real_distribution<double>& unit);
  absl::Status PlaceDrones(std::mt19937_64& rng, std::uniform_real_distribution<double>& unit);
  WorldVector Slot(int i, const WorldVector& reference) const;

  SwarmConfig config_;
  std::unique_ptr<Channel> channel_;
  std::mt19937_64 sensor_rng_;  // sensor noise, reseeded on every Reset
  InboxFilter* filter_ = nullptr;
  std::vector<Eigen::Vector2d> offsets_;  // formation frame

  int step_ = -1;
  WorldVector start_ = WorldVector::Zero();
  WorldVector endpoint_ = WorldVector::Zero();
  Eigen::Vector2d heading_ = Eigen::Vector2d::UnitX();  // horizontal, orients the V
  WorldVector direction_ = WorldVector::UnitX();         // unit, S toward E: the reference's path
  double mission_length_ = 0;
  std::vector<WorldVector> positions_;
  std::vector<WorldVector> velocities_;
  std::vector<AgentInfo> infos_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_SWARM_ENV_H_
