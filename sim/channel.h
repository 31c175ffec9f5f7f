// The communication channel between a drone's broadcast and its peers' receipt.
//
// Every step each drone broadcasts one message holding its own state (see swarm_env.h for the
// layout). The channel decides, per (sender, receiver) link, what the receiver actually gets, and
// labels whether that is a faithful copy. It is a separate component so that compromise injectors,
// delays and filters can be placed on each link without touching the environment.
#ifndef TIF_SIM_CHANNEL_H_
#define TIF_SIM_CHANNEL_H_

#include <cstdint>
#include <vector>

#include "Eigen/Core"

namespace tif::sim {

struct ReceivedMessage {
  Eigen::VectorXd payload;
  bool compromised = false;  // ground truth: the payload is not what the sender broadcast
  bool flagged = false;      // set by an inbox filter that judged the message untrusted
};

// What one receiver holds at a step: one entry per sender, indexed by sender id. The entry at the
// receiver's own index carries its own true state (it needs no channel) and is never compromised.
struct Inbox {
  std::vector<ReceivedMessage> messages;
};

// Not thread-safe: one channel per environment.
class Channel {
 public:
  virtual ~Channel() = default;
  // Called by the environment on reset, before the step-0 broadcast.
  virtual void Reset(int num_agents, uint64_t seed) = 0;
  // `broadcast[j]` is what sender j sent at `step`; returns what `receiver` gets from `sender`.
  virtual ReceivedMessage Deliver(int step, int sender, int receiver,
                                  const std::vector<Eigen::VectorXd>& broadcast) = 0;
};

// The ideal channel of the paper's training regime: every message arrives intact.
class CleanChannel final : public Channel {
 public:
  void Reset(int, uint64_t) override {}
  ReceivedMessage Deliver(int, int sender, int,
                          const std::vector<Eigen::VectorXd>& broadcast) override {
    return {broadcast[sender], false};
  }
};

// Every receiver keeps getting the step-0 message of every peer: the worst case of a stale link,
// used to measure how much the policy relies on its peers' messages.
class FrozenAtStartChannel final : public Channel {
 public:
  void Reset(int num_agents, uint64_t) override {
    first_.assign(num_agents, Eigen::VectorXd());
  }
  ReceivedMessage Deliver(int step, int sender, int,
                          const std::vector<Eigen::VectorXd>& broadcast) override {
    if (step == 0 || first_[sender].size() == 0) first_[sender] = broadcast[sender];
    const bool stale = step > 0 && !first_[sender].isApprox(broadcast[sender]);
    return {first_[sender], stale};
  }

 private:
  std::vector<Eigen::VectorXd> first_;
};

}  // namespace tif::sim

#endif  // TIF_SIM_CHANNEL_H_
