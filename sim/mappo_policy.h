// The pre-trained MAPPO policy for decentralised execution, each drone reading only its own
// observation. Two layouts: one actor per drone, or one actor shared by all drones (parameter
// sharing) that reads the observation followed by the drone's one-hot id. Actions are Gaussian
// in training; execution uses the mean.
//
// File format, little-endian, sealed with a 64-bit FNV-1a checksum (byte_io.h):
//   version 2: "TIFPOL" | u32 version | u32 num_agents | u32 spatial_dims | u32 shared (0 or 1)
//              | u32 observation_size | u32 action_size | f64 action_scale
//              | per actor (num_agents, or 1 when shared): normalizer, MLP, log_std vector
//   version 1 (read only): as version 2 without spatial_dims (2) and shared (0).
#ifndef TIF_SIM_MAPPO_POLICY_H_
#define TIF_SIM_MAPPO_POLICY_H_

#include <random>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/mlp.h"
#include "models/running_normalizer.h"
#include "sim/controller.h"
#include "sim/swarm_env.h"

namespace tif::sim {

struct Actor {
  RunningNormalizer observation_normalizer;  // over the network's whole input
  Mlp network;              // normalised input -> action mean (in units of action_scale)
  Eigen::VectorXd log_std;  // state-independent
};

// How a policy's actors are laid out.
struct PolicyLayout {
  int num_agents = 0;
  int spatial_dims = 2;
  bool shared = false;  // one actor for all drones, its input extended by a one-hot id
};

// The shared actor's input: the observation followed by the one-hot id of `agent`.
Eigen::VectorXd SharedActorInput(const Eigen::VectorXd& observation, int agent, int num_agents);
// Column-wise for a batch of one agent's observations.
Eigen::MatrixXd SharedActorInput(const Eigen::MatrixXd& observations, int agent, int num_agents);

// Immutable after construction; Act is safe to call concurrently.
class MappoPolicy final : public Controller {
 public:
  static constexpr uint32_t kFormatVersion = 2;

  // REQUIRES: actors.size() is layout.num_agents, or 1 when layout.shared.
  MappoPolicy(std::vector<Actor> actors, double action_scale, PolicyLayout layout)
      : actors_(std::move(actors)), action_scale_(action_scale), layout_(layout) {}

  static absl::StatusOr<MappoPolicy> FromBytes(absl::string_view bytes);
  std::string ToBytes() const;
  static absl::StatusOr<MappoPolicy> LoadFile(const std::string& path);
  absl::Status SaveFile(const std::string& path) const;

  // INVALID_ARGUMENT when the policy was trained for another swarm size, dimension or
  // observation layout.
  absl::Status CheckCompatible(const SwarmConfig& config) const override;
  // `config` with the swarm this policy flies: its size and its dimension.
  SwarmConfig Swarm(SwarmConfig config = {}) const {
    config.num_agents = num_agents();
    config.spatial_dims = spatial_dims();
    return config;
  }

  std::string name() const override { return "mappo"; }
  Eigen::VectorXd Act(int agent, const Eigen::VectorXd& observation) const override;

  int num_agents() const { return layout_.num_agents; }
  int spatial_dims() const { return layout_.spatial_dims; }
  bool shared() const { return layout_.shared; }
  // The environment's observation (the shared actor's id is not counted).
  int observation_size() const {
    return actors_.front().network.input_size() - (shared() ? num_agents() : 0);
  }
  double action_scale() const { return action_scale_; }
  // The actor that flies `agent` (the same one for every drone when shared).
  const Actor& actor(int agent) const { return actors_[shared() ? 0 : agent]; }

 private:
  std::vector<Actor> actors_;
  double action_scale_;
  PolicyLayout layout_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_MAPPO_POLICY_H_
