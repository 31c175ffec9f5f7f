#include "sim/controller.h"

#include "absl/strings/str_cat.h"
#include "sim/swarm_env.h"

namespace tif::sim {

absl::Status CheckSpatialDims(const std::string& controller, int spatial_dims,
                              const SwarmConfig& config) {
  if (spatial_dims == config.spatial_dims) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("controller ", controller, " flies in ",
                                                 spatial_dims, "D, the swarm flies in ",
                                                 config.spatial_dims, "D"));
}

}  // namespace tif::sim
