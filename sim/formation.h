// V-formation geometry.
//
// Slots are given in the formation frame: x points along the direction of travel, y to the left.
// The leader (agent 0) sits at the tip (0, 0). Followers fill the two wings alternately, left first:
// agent k >= 1 has rank r = (k + 1) / 2 (integer division) and side s = +1 for odd k, -1 for even k,
// and sits at (-r * spacing * cos(a), s * r * spacing * sin(a)), where a is the wing half-angle.
// Adjacent slots on a wing are therefore exactly `spacing` apart, and the two rank-1 slots are
// 2 * spacing * sin(a) apart. This is the echelon-of-geese layout used in formation-flight
// literature (a leader with staggered wingmen). With a half-angle of 30 degrees or more no two
// slots are closer than `spacing`; the default 35 degrees puts the rank-1 pair 1.15 spacings apart.
#ifndef TIF_SIM_FORMATION_H_
#define TIF_SIM_FORMATION_H_

#include <vector>

#include "Eigen/Core"

namespace tif::sim {

// REQUIRES: num_agents >= 1, spacing > 0, 0 < half_angle_rad < pi/2.
std::vector<Eigen::Vector2d> VFormationOffsets(int num_agents, double spacing,
                                               double half_angle_rad);

// Rotates a formation-frame offset into the world frame for a unit heading vector.
inline Eigen::Vector2d FormationToWorld(const Eigen::Vector2d& offset,
                                        const Eigen::Vector2d& heading) {
  return {heading.x() * offset.x() - heading.y() * offset.y(),
          heading.y() * offset.x() + heading.x() * offset.y()};
}

}  // namespace tif::sim

#endif  // TIF_SIM_FORMATION_H_
