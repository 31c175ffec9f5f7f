#include "sim/formation.h"

#include <cmath>

namespace tif::sim {

std::vector<Eigen::Vector2d> VFormationOffsets(int num_agents, double spacing,
                                               double half_angle_rad) {
  std::vector<Eigen::Vector2d> offsets;
  offsets.reserve(num_agents);
  offsets.emplace_back(0.0, 0.0);
  for (int k = 1; k < num_agents; ++k) {
    const int rank = (k + 1) / 2;
    const double side = (k % 2 == 1) ? 1.0 : -1.0;
    offsets.emplace_back(-rank * spacing * std::cos(half_angle_rad),
                         side * rank * spacing * std::sin(half_angle_rad));
  }
  return offsets;
}

}  // namespace tif::sim
