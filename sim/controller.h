// Anything that maps a drone's observation to a commanded velocity: the trained MAPPO policy and
// the reference controllers it is compared against.
#ifndef TIF_SIM_CONTROLLER_H_
#define TIF_SIM_CONTROLLER_H_

#include <string>

#include "Eigen/Core"
#include "absl/status/status.h"

namespace tif::sim {

struct SwarmConfig;  // sim/swarm_env.h

// Thread-safety: Act is const and safe to call concurrently.
class Controller {
 public:
  virtual ~Controller() = default;
  virtual std::string name() const = 0;
  // INVALID_ARGUMENT when the controller cannot fly `config`'s swarm (another size, dimension
  // or observation layout than it reads): Act would read past the observations it is given.
  // RecordBaseline and RunEpisodes ask this before any step.
  virtual absl::Status CheckCompatible(const SwarmConfig& config) const = 0;
  // Deterministic action of `agent` for its observation (swarm_env.h layout).
  virtual Eigen::VectorXd Act(int agent, const Eigen::VectorXd& observation) const = 0;
};

// INVALID_ARGUMENT unless `config` flies in `spatial_dims` dimensions.
absl::Status CheckSpatialDims(const std::string& controller, int spatial_dims,
                              const SwarmConfig& config);

// Commands zero velocity: the floor any controller must beat.
class ZeroController final : public Controller {
 public:
  explicit ZeroController(int spatial_dims = 2) : dims_(spatial_dims) {}
  std::string name() const override { return "zero_action"; }
  absl::Status CheckCompatible(const SwarmConfig& config) const override {
    return CheckSpatialDims(name(), dims_, config);
  }
  Eigen::VectorXd Act(int, const Eigen::VectorXd&) const override {
    return Eigen::VectorXd::Zero(dims_);
  }

 private:
  int dims_;
};

// Flies straight at the slot: cmd = gain * (slot - p), clipped by the environment. Uses no peer
// information, so it is immune to the channel; its steady-state lag behind a slot moving at
// cruise speed v is about v / gain.
class ProportionalController final : public Controller {
 public:
  explicit ProportionalController(double gain = 5.0, int spatial_dims = 2)
      : gain_(gain), dims_(spatial_dims) {}
  std::string name() const override { return "proportional"; }
  absl::Status CheckCompatible(const SwarmConfig& config) const override {
    return CheckSpatialDims(name(), dims_, config);
  }
  Eigen::VectorXd Act(int, const Eigen::VectorXd& observation) const override {
    return gain_ * observation.segment(2 * dims_, dims_);  // slot - p
  }

 private:
  double gain_;
  int dims_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_CONTROLLER_H_
