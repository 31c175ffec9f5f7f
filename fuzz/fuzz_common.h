// Shared by the fuzz targets: a small valid baseline (synthetic straight flights, no simulator,
// so the targets link only what they fuzz) and a core with one fitted agent.
#ifndef TIF_FUZZ_FUZZ_COMMON_H_
#define TIF_FUZZ_FUZZ_COMMON_H_

#include <cmath>
#include <vector>

#include "models/agent_filter.h"
#include "models/message_schema.h"

namespace tif::fuzz {

// Three drones flying side by side at constant velocity with a small deterministic wobble; the
// receiver is drone 0. `episodes` episodes of `steps` steps.
inline std::vector<Episode> StraightFlights(int episodes, int steps) {
  std::vector<Episode> out(episodes);
  for (int e = 0; e < episodes; ++e) {
    const double heading = 0.7 * e;
    const double vx = std::cos(heading), vy = std::sin(heading);
    for (int t = 0; t < steps; ++t) {
      Frame f;
      f.step = t;
      auto state = [&](int i) {
        Eigen::VectorXd s(4);
        const double wobble = 0.01 * std::sin(0.37 * t + i + e);
        s << vx * 0.1 * t - 2.0 * i * vy + wobble, vy * 0.1 * t + 2.0 * i * vx - wobble,
            vx + wobble, vy - wobble;
        return s;
      };
      f.own = state(0);
      for (int i = 1; i < 3; ++i) {
        f.senders.push_back(i);
        f.messages.push_back(state(i));
      }
      out[e].push_back(f);
    }
  }
  return out;
}

inline FilterSpec SmallSpec() {
  FilterSpec spec;
  spec.schema = SwarmMessageSchema();
  return spec;
}

}  // namespace tif::fuzz

#endif  // TIF_FUZZ_FUZZ_COMMON_H_
