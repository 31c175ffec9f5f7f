// Compromise of the channel between broadcast and receipt (the paper's section 6.1, extended).
//
// Types, applied to the position and velocity of a message ([x, y, vx, vy]):
//   freeze     the receiver keeps getting the sender's last clean value (replay, or a lost link
//              that repeats its last packet) for as long as the compromise lasts
//   offset     a constant bias: position + offset_m in a direction drawn once per link (or, for a
//              faulty agent, per sender) and episode; velocity unchanged
//   noise      Gaussian noise: position + N(0, noise_position_m^2),
//              velocity + N(0, noise_velocity^2)
//   random     implausible random values: position uniform within +-random_position_m of the world
//              origin, velocity uniform within +-random_velocity
// and the subtler ones, each keeping the message near the truth or physically plausible:
//   drift      a position bias that grows by drift_m_per_step at every step of a compromise run
//              (k drift_m_per_step at its k-th step), in a direction drawn like offset's;
//              velocity unchanged
//   ar1        coloured noise on the position: e_k = ar1_rho e_{k-1} + sqrt(1 - rho^2) sd z_k per
//              component, started from its stationary law N(0, sd^2) at a run's first step;
//              sd is ar1_position_m (unset: noise_position_m); velocity unchanged
//   gauss_all  Gaussian noise on every component of the message: position sd noise_position_m,
//              velocity sd noise_velocity. Messages hold only position and velocity, so it is
//              the same corruption as noise, draw for draw; it keeps its own name so that grids
//              and reports can name it
//   replay     the sender's own genuine message of replay_delay steps earlier (before the
//              channel has seen that many steps of it: the oldest genuine one it has)
//   spoof      a constant velocity bias of spoof_velocity in a direction drawn like offset's,
//              added to the velocity, and the position it integrates to: the position bias grows
//              by bias * dt each step of the run, so p_k - p_{k-1} = v_k dt holds for the lie as
//              well as it holds for the sender's genuine messages
//   mimic      spoof with a velocity bias that ramps at mimic_acceleration (mimic_acceleration
//              k dt at the run's k-th step) up to mimic_max_velocity: a drone pulled away
//              gently enough to look like flight
// The growing and coloured kinds (drift, ar1, spoof, mimic) start again from zero (ar1: from its
// stationary law) at every compromise run: a clean message in between shows the truth, and a
// liar that picked up where it left off would jump. They are meant for long runs (bursts,
// takeover); at an independent rate most runs last one step.
// Defaults are relative to the formation spacing (2 m) and the maximum speed (2 m/s): offset 4 m
// (two spacings), position noise 2 m (one spacing), velocity noise 1 m/s (half the maximum
// speed), random positions within 100 m and velocities within 10 m/s. Much smaller ones barely
// move the formation of a policy trained to hold it, so they would measure nothing.
//
// Processes, for a compromise rate r:
//   independent  every received message is compromised with probability r (the paper's setting)
//   bursts       a two-state Markov chain per link: a clean link turns bad with probability
//                p = r / ((1 - r) L) per step and a bad link recovers with probability 1 / L, so
//                bursts last L = mean_burst_length steps on average (geometric) and the long-run
//                share of compromised messages is r; the chain starts in its stationary state
//   takeover     takeover_senders senders, drawn per episode, are taken over at one step drawn
//                uniformly in [takeover_first, takeover_last) and lie to every receiver from then
//                to the end of the episode; r is not used. A minority only: a swarm whose
//                majority lies has no truth left to recover (ValidateCompromiseForSwarm)
// Scope: per (sender, receiver) link by default; with faulty_agent, per sender: every receiver
// gets the same corrupted message from a bad sender at the same steps. (A taken-over sender
// lies to every receiver either way; per link, each receiver gets a lie of its own.)
//
// Every delivered message carries its ground truth: compromised is true exactly when the
// message was manipulated (a freeze of a hovering sender is still a compromise).
#ifndef TIF_SIM_COMPROMISE_H_
#define TIF_SIM_COMPROMISE_H_

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "sim/channel.h"

namespace tif::sim {

enum class CompromiseType {
  kFreeze,
  kOffset,
  kNoise,
  kRandom,
  kDrift,
  kAr1,
  kGaussAll,
  kReplay,
  kSpoof,
  kMimic
};
enum class CompromiseProcess { kIndependent, kBursts, kTakeover };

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
  double drift_m_per_step = 0.03;
  double ar1_rho = 0.9;
  std::optional<double> ar1_position_m;  // m, stationary sd; unset: noise_position_m
  int replay_delay = 20;                 // steps
  double spoof_velocity = 0.3;           // m/s
  double mimic_acceleration = 0.2;       // m/s^2
  double mimic_max_velocity = 0.6;       // m/s
  // s, the environment's step (SwarmConfig::dt): spoof and mimic integrate their velocity lie
  // over it. Whoever builds the channel of an environment sets it from that environment.
  double dt = 0.1;
  int takeover_first = 30;  // steps; the takeover starts in [takeover_first, takeover_last)
  int takeover_last = 120;
  int takeover_senders = 1;
};

// INVALID_ARGUMENT naming the field, its value and what is expected.
absl::Status ValidateCompromise(const CompromiseSpec& spec);
// ValidateCompromise, and for a takeover: fewer than half of the num_agents drones taken over.
absl::Status ValidateCompromiseForSwarm(const CompromiseSpec& spec, int num_agents);

// Not thread-safe; one per environment. Messages must be [position, velocity] of 2 or 3
// dimensions each ([x, y, vx, vy] or [x, y, z, vx, vy, vz]).
// REQUIRES: ValidateCompromiseForSwarm(spec, num_agents).ok() for the num_agents of every
// Reset (a takeover of too many senders is cut to the largest minority rather than refused).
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
    double offset_azimuth = 0;   // drawn with the link's state
    // Unit; set on the first offset, drift, spoof or mimic, when the dims are known.
    Eigen::VectorXd offset_direction;
    int last_step = -1;
    ReceivedMessage last_delivery;  // faulty-agent mode: what every receiver gets this step
    int run_steps = 0;              // compromised deliveries in a row, the current one included
    Eigen::VectorXd bias;           // drift, spoof, mimic: the position bias reached in this run
    Eigen::VectorXd ar1;            // ar1: the noise of the run's last step
  };
  // The state a (sender, receiver) message uses: the link's, or the sender's for a faulty agent.
  LinkState& State(int sender, int receiver);
  bool Advance(LinkState& state, int sender, int step);
  ReceivedMessage Corrupt(LinkState& state, int sender, const Eigen::VectorXd& sent);
  const Eigen::VectorXd& Direction(LinkState& state, int dims);
  void AddGrowingBias(LinkState& state, int dims, Eigen::VectorXd& message);
  void AddAr1(LinkState& state, int dims, Eigen::VectorXd& message);
  void DrawTakeover(int num_agents);
  void Remember(int step, int sender, const Eigen::VectorXd& sent);

  CompromiseSpec spec_;
  std::mt19937_64 rng_;
  std::map<std::pair<int, int>, LinkState> states_;
  // replay: each sender's genuine messages of the last replay_delay + 1 steps, oldest first.
  std::map<int, std::deque<std::pair<int, Eigen::VectorXd>>> history_;
  // takeover: which senders lie this episode, and from which step on.
  std::vector<bool> taken_over_;
  int takeover_step_ = 0;
};

}  // namespace tif::sim

#endif  // TIF_SIM_COMPROMISE_H_
