// The pre-trained MAPPO policy for decentralised execution: one actor per drone, each reading only
// its own observation. Actions are Gaussian in training; execution uses the mean.
//
// File format (version 1), little-endian, sealed with a 64-bit FNV-1a checksum (byte_io.h):
//   "TIFPOL" | u32 version | u32 num_agents | u32 observation_size | u32 action_size
//   | f64 action_scale | per agent: normalizer, MLP, log_std vector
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
  RunningNormalizer observation_normalizer;
  Mlp network;              // normalised observation -> action mean (in units of action_scale)
  Eigen::VectorXd log_std;  // state-independent
};

// Immutable after construction; Act is safe to call concurrently.
class MappoPolicy final : public Controller {
 public:
  static constexpr uint32_t kFormatVersion = 1;

  MappoPolicy(std::vector<Actor> actors, double action_scale)
      : actors_(std::move(actors)), action_scale_(action_scale) {}

  static absl::StatusOr<MappoPolicy> FromBytes(absl::string_view bytes);
  std::string ToBytes() const;
  static absl::StatusOr<MappoPolicy> LoadFile(const std::string& path);
  absl::Status SaveFile(const std::string& path) const;

  // INVALID_ARGUMENT when the policy was trained for another swarm size or observation layout.
  absl::Status CheckCompatible(const SwarmConfig& config) const;

  std::string name() const override { return "mappo"; }
  Eigen::VectorXd Act(int agent, const Eigen::VectorXd& observation) const override;

  int num_agents() const { return static_cast<int>(actors_.size()); }
  int observation_size() const { return actors_.front().network.input_size(); }
  double action_scale() const { return action_scale_; }
  const Actor& actor(int agent) const { return actors_[agent]; }

 private:
  std::vector<Actor> actors_;
  double action_scale_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_MAPPO_POLICY_H_
