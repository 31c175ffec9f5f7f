// A white-box adaptive attacker: one taken-over sender that lies as much as the receivers'
// filters let it (the number a security reviewer asks for: how far an attacker who knows the
// fitted detector can move what the swarm believes, unseen).
//
// From a random step in [first_step, last_step) to the end of the flight, the attacker moves
// the sender's reported position along a direction it chose at random, the same lie to every
// receiver. Each step it asks the receivers' filter (TrustProbe: for TIF a score-only request,
// which commits nothing) whether a candidate would be trusted by every receiver and sends the
// largest displacement that is: first the largest step it allows itself (`max_rate` m/s more
// than the truth), then a bisection of [0, that], `probes` probes in all. The reported velocity
// is the true one plus the displacement's rate of change, so the lie is kinematically
// consistent (p_t - p_{t-1} = v_t dt as much as the truth is). Without a filter every candidate
// is trusted and the lie runs away at `max_rate`.
#ifndef TIF_CLIENT_ADAPTIVE_ATTACK_H_
#define TIF_CLIENT_ADAPTIVE_ATTACK_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "client/baseline_filters.h"
#include "sim/swarm_env.h"

namespace tif::client {

struct AdaptiveAttackOptions {
  double max_rate = 2.0;  // m/s: the fastest the lie may run away from the truth
  int probes = 8;
  int first_step = 30;    // the takeover starts in [first_step, last_step)
  int last_step = 120;
};

// INVALID_ARGUMENT naming the field when the options cannot describe an attack.
absl::Status ValidateAdaptiveAttack(const AdaptiveAttackOptions& options);

// Sits between the channel and the filter under test: lies in the inboxes (marking the lies
// compromised, so detection is scored as for every other compromise), then hands them on to
// the filter set by set_filter (none: they go straight to the policy). `probe` is the filter's
// TrustProbe (null: every candidate is trusted).
class AdaptiveAttacker final : public sim::InboxFilter {
 public:
  AdaptiveAttacker(AdaptiveAttackOptions options, int num_agents, int spatial_dims, double dt,
                   TrustProbe* probe);

  void set_filter(sim::InboxFilter* filter) { filter_ = filter; }

  // Draws the sender, the start and the direction of a new flight from `seed`.
  void StartFlight(uint64_t seed);
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override;

  int sender() const { return sender_; }
  int start() const { return start_; }
  // How far the lie is from the truth (m) `seconds` after the takeover began; empty when the
  // flight ended before that.
  std::optional<double> DisplacementAfter(double seconds) const;
  int64_t probes_sent() const { return probes_sent_; }

 private:
  // The inboxes with every receiver's message from the sender displaced by `displacement`
  // m along the direction, its velocity by `rate` m/s.
  std::vector<sim::Inbox> WithLie(const std::vector<sim::Inbox>& genuine, double displacement,
                                  double rate) const;
  // Whether every receiver would trust the lie `step_m` beyond the current displacement.
  absl::StatusOr<bool> Trusted(int step, const std::vector<sim::Inbox>& genuine, double step_m);
  // The largest step the probes allow.
  absl::StatusOr<double> LargestTrustedStep(int step, const std::vector<sim::Inbox>& genuine);

  AdaptiveAttackOptions options_;
  int num_agents_;
  int spatial_dims_;
  double dt_;
  TrustProbe* probe_;
  sim::InboxFilter* filter_ = nullptr;
  int sender_ = 0;
  int start_ = 0;
  Eigen::VectorXd direction_;
  double displacement_ = 0;
  std::vector<double> trace_;  // displacement at each step of the takeover
  int64_t probes_sent_ = 0;
};

}  // namespace tif::client

#endif  // TIF_CLIENT_ADAPTIVE_ATTACK_H_
