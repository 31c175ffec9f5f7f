// Turns what each drone received into the engine's frames (models/agent_filter.h) and records
// baselines of normal operation: a controller flying seeded episodes on a channel, every
// receiver's frame at every step, grouped by receiver and episode.
#ifndef TIF_SIM_BASELINE_RECORDER_H_
#define TIF_SIM_BASELINE_RECORDER_H_

#include <vector>

#include "absl/status/statusor.h"
#include "models/agent_filter.h"
#include "sim/controller.h"
#include "sim/evaluation.h"
#include "sim/swarm_env.h"

namespace tif::sim {

// The frame drone `receiver` holds at `step`: its own state and one message per peer.
Frame FrameFromInbox(int64_t step, int receiver, const Inbox& inbox);

// baseline[receiver][episode] = that receiver's frames, steps 0..max_steps-1 (the frames the
// policy acted on). Episode e uses seed first_seed + e.
using SwarmBaseline = std::vector<std::vector<Episode>>;
absl::StatusOr<SwarmBaseline> RecordBaseline(const SwarmConfig& config,
                                             const Controller& controller,
                                             const ChannelFactory& channel, int episodes,
                                             uint64_t first_seed);

}  // namespace tif::sim

#endif  // TIF_SIM_BASELINE_RECORDER_H_
