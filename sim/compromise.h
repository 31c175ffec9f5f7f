// Compromise of the channel between broadcast and receipt (the paper's section 6.1, extended).
//
// Types, applied to the position and velocity of a message ([x, y, vx, vy]):
//   freeze  the receiver keeps getting the sender's last clean value (replay, or a lost link that
//           repeats its last packet) for as long as the compromise lasts
//   offset  a constant bias: position + offset_m in a direction drawn once per link (or, for a
//           faulty agent, per sender) and episode; velocity unchanged
//   noise   Gaussian noise: position + N(0, noise_position_m^2), velocity + N(0, noise_velocity^2)
//   random  implausible random values: position uniform within +-random_position_m of the world
//           origin, velocity uniform within +-random_velocity
// Defaults are relative to the formation spacing (2 m) and the maximum speed (2 m/s): offset 4 m
// (two spacings), position noise 2 m (one spacing), velocity noise 1 m/s (half the maximum
// speed), random positions within 100 m and velocities within 10 m/s. Smaller ones barely move
// this policy (an offset of half a spacing at a 20% rate raised its formation error by 4%), so
// they would measure nothing.
//
// Processes, for a compromise rate r:
//   independent  every received message is compromised with probability r (the paper's setting)
//   bursts       a two-state Markov chain per link: a clean link turns bad with probability
//                p = r / ((1 - r) L) per step and a bad link recovers with probability 1 / L, so
//                bursts last L = mean_burst_length steps on average (geometric) and the long-run
//                share of compromised messages is r; the chain starts in its stationary state
// Scope: per (sender, receiver) link by default; with faulty_agent, per sender: every receiver
// gets the same corrupted message from a bad sender at the same steps.
//
// Every delivered message carries its ground truth: compromised is true exactly when the
// message was manipulated (a freeze of a hovering sender is still a compromise).
#ifndef TIF_SIM_COMPROMISE_H_
#define TIF_SIM_COMPROMISE_H_

#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "sim/channel.h"

namespace tif::sim {

enum class CompromiseType { kFreeze, kOffset, kNoise, kRandom };
enum class CompromiseProcess { kIndependent, kBursts };

std::string CompromiseTypeName(CompromiseType t);
absl::StatusOr<CompromiseType> CompromiseTypeByName(const std::string& name);
std::string CompromiseProcessName(CompromiseProcess p);
absl::StatusOr<CompromiseProcess> CompromiseProcessByName(const std::string& name);

struct CompromiseSpec {
  CompromiseType type = CompromiseType::kNoise;
  double rate = 0.1;
  CompromiseProcess process = CompromiseProcess::kIndependent;
  double mean_burst_length = 10.0;  // steps
  bool faulty_agent = false;
  double offset_m = 4.0;
  double noise_position_m = 2.0;
  double noise_velocity = 1.0;
  double random_position_m = 100.0;
  double random_velocity = 10.0;
};

absl::Status ValidateCompromise(const CompromiseSpec& spec);

// Not thread-safe; one per environment. Messages must be [position, velocity] of 2 or 3
// dimensions each ([x, y, vx, vy] or [x, y, z, vx, vy, vz]).
class CompromisedChannel final : public Channel {
 public:
  explicit CompromisedChannel(const CompromiseSpec& spec) : spec_(spec) {}

  void Reset(int num_agents, uint64_t seed) override;
  ReceivedMessage Deliver(int step, int sender, int receiver,
                          const std::vector<Eigen::VectorXd>& broadcast) override;

 private:
  struct LinkState {
    bool bad = false;
    Eigen::VectorXd last_clean;  // what a freeze repeats
    double offset_azimuth = 0;       // drawn with the link's state
    Eigen::VectorXd offset_direction;  // unit; set on the first offset, when the dims are known
    int last_step = -1;
    ReceivedMessage last_delivery;  // faulty-agent mode: what every receiver gets this step
  };
  // The state a (sender, receiver) message uses: the link's, or the sender's for a faulty agent.
  LinkState& State(int sender, int receiver);
  bool Advance(LinkState& state);
  ReceivedMessage Corrupt(LinkState& state, const Eigen::VectorXd& sent);

  CompromiseSpec spec_;
  std::mt19937_64 rng_;
  std::map<std::pair<int, int>, LinkState> states_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_COMPROMISE_H_
