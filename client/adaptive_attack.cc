#include "client/adaptive_attack.h"

#include <cmath>
#include <random>
#include <utility>

#include "absl/strings/str_format.h"

namespace tif::client {

absl::Status ValidateAdaptiveAttack(const AdaptiveAttackOptions& options) {
  if (!(options.max_rate > 0) || !std::isfinite(options.max_rate)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "adaptive attack: max_rate %g m/s (expected a positive finite rate)", options.max_rate));
  }
  if (options.probes < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("adaptive attack: probes %d (expected at least 1)", options.probes));
  }
  if (options.first_step < 1 || options.last_step <= options.first_step) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "adaptive attack: takeover start in [%d, %d) (expected 1 <= first < last: the receivers "
        "must have heard the sender before it lies)",
        options.first_step, options.last_step));
  }
  return absl::OkStatus();
}

AdaptiveAttacker::AdaptiveAttacker(AdaptiveAttackOptions options, int num_agents,
                                   int spatial_dims, double dt, TrustProbe* probe)
    : options_(options),
      num_agents_(num_agents),
      spatial_dims_(spatial_dims),
      dt_(dt),
      probe_(probe),
      direction_(Eigen::VectorXd::Unit(spatial_dims, 0)) {}

void AdaptiveAttacker::StartFlight(uint64_t seed) {
  std::mt19937_64 rng(seed);
  sender_ = std::uniform_int_distribution<int>(0, num_agents_ - 1)(rng);
  start_ = std::uniform_int_distribution<int>(options_.first_step, options_.last_step - 1)(rng);
  std::normal_distribution<double> normal;
  for (int a = 0; a < spatial_dims_; ++a) direction_(a) = normal(rng);
  direction_.normalize();
  displacement_ = 0;
  trace_.clear();
}

std::vector<sim::Inbox> AdaptiveAttacker::WithLie(const std::vector<sim::Inbox>& genuine,
                                                  double displacement, double rate) const {
  std::vector<sim::Inbox> out = genuine;
  for (int r = 0; r < num_agents_; ++r) {
    if (r == sender_) continue;
    sim::ReceivedMessage& m = out[r].messages[sender_];
    m.payload.head(spatial_dims_) += displacement * direction_;
    m.payload.segment(spatial_dims_, spatial_dims_) += rate * direction_;
    m.compromised = true;
  }
  return out;
}

absl::StatusOr<bool> AdaptiveAttacker::Trusted(int step, const std::vector<sim::Inbox>& genuine,
                                               double step_m) {
  if (probe_ == nullptr) return true;
  ++probes_sent_;
  auto flags = probe_->Probe(step, WithLie(genuine, displacement_ + step_m, step_m / dt_));
  if (!flags.ok()) return flags.status();
  for (int r = 0; r < num_agents_; ++r) {
    if (r != sender_ && (*flags)[r][sender_]) return false;
  }
  return true;
}

absl::StatusOr<double> AdaptiveAttacker::LargestTrustedStep(
    int step, const std::vector<sim::Inbox>& genuine) {
  double hi = options_.max_rate * dt_;
  auto widest = Trusted(step, genuine, hi);
  if (!widest.ok()) return widest.status();
  if (*widest) return hi;
  double lo = 0;
  for (int k = 1; k < options_.probes; ++k) {
    const double mid = 0.5 * (lo + hi);
    auto trusted = Trusted(step, genuine, mid);
    if (!trusted.ok()) return trusted.status();
    (*trusted ? lo : hi) = mid;
  }
  return lo;
}

absl::Status AdaptiveAttacker::Filter(int step, std::vector<sim::Inbox>& inboxes) {
  if (step >= start_) {
    auto step_m = LargestTrustedStep(step, inboxes);
    if (!step_m.ok()) return step_m.status();
    displacement_ += *step_m;
    trace_.push_back(displacement_);
    inboxes = WithLie(inboxes, displacement_, *step_m / dt_);
  }
  return filter_ != nullptr ? filter_->Filter(step, inboxes) : absl::OkStatus();
}

std::optional<double> AdaptiveAttacker::DisplacementAfter(double seconds) const {
  const long k = std::lround(seconds / dt_);
  if (k < 0 || k >= static_cast<long>(trace_.size())) return std::nullopt;
  return trace_[k];
}

}  // namespace tif::client
