#include "sim/compromise.h"

#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace tif::sim {

std::string CompromiseTypeName(CompromiseType t) {
  switch (t) {
    case CompromiseType::kFreeze: return "freeze";
    case CompromiseType::kOffset: return "offset";
    case CompromiseType::kNoise: return "noise";
    case CompromiseType::kRandom: return "random";
  }
  return "unknown";
}

absl::StatusOr<CompromiseType> CompromiseTypeByName(const std::string& name) {
  for (auto t : {CompromiseType::kFreeze, CompromiseType::kOffset, CompromiseType::kNoise,
                 CompromiseType::kRandom}) {
    if (CompromiseTypeName(t) == name) return t;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown compromise type '", name,
                                                 "', expected freeze, offset, noise or random"));
}

std::string CompromiseProcessName(CompromiseProcess p) {
  return p == CompromiseProcess::kIndependent ? "independent" : "bursts";
}

absl::StatusOr<CompromiseProcess> CompromiseProcessByName(const std::string& name) {
  if (name == "independent") return CompromiseProcess::kIndependent;
  if (name == "bursts") return CompromiseProcess::kBursts;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown compromise process '", name, "', expected independent or bursts"));
}

absl::Status ValidateCompromise(const CompromiseSpec& s) {
  if (!(s.rate >= 0 && s.rate < 1)) {
    return absl::InvalidArgumentError(absl::StrCat("compromise rate is ", s.rate,
                                                   ", expected [0, 1)"));
  }
  if (!(s.mean_burst_length >= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("mean_burst_length is ", s.mean_burst_length,
                                                   ", expected >= 1 step"));
  }
  if (s.offset_m < 0 || s.noise_position_m < 0 || s.noise_velocity < 0 ||
      s.random_position_m < 0 || s.random_velocity < 0) {
    return absl::InvalidArgumentError("compromise magnitudes must be non-negative");
  }
  return absl::OkStatus();
}

void CompromisedChannel::Reset(int, uint64_t seed) {
  rng_.seed(seed);
  states_.clear();
}

CompromisedChannel::LinkState& CompromisedChannel::State(int sender, int receiver) {
  const std::pair<int, int> key{sender, spec_.faulty_agent ? -1 : receiver};
  auto [it, inserted] = states_.try_emplace(key);
  if (inserted) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    it->second.offset_azimuth = 2 * std::numbers::pi * unit(rng_);
    // Start the burst chain in its stationary state.
    if (spec_.process == CompromiseProcess::kBursts) it->second.bad = unit(rng_) < spec_.rate;
  }
  return it->second;
}

bool CompromisedChannel::Advance(LinkState& s) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  if (spec_.rate <= 0) return false;
  if (spec_.process == CompromiseProcess::kIndependent) return unit(rng_) < spec_.rate;
  const double exit = 1.0 / spec_.mean_burst_length;
  const double enter = std::min(1.0, spec_.rate / ((1.0 - spec_.rate) * spec_.mean_burst_length));
  if (s.last_step >= 0) s.bad = s.bad ? unit(rng_) >= exit : unit(rng_) < enter;
  return s.bad;
}

ReceivedMessage CompromisedChannel::Corrupt(LinkState& s, const Eigen::VectorXd& sent) {
  Eigen::VectorXd m = sent;
  const int dims = static_cast<int>(sent.size()) / 2;  // [position, velocity]
  switch (spec_.type) {
    case CompromiseType::kFreeze:
      m = s.last_clean.size() == sent.size() ? s.last_clean : sent;
      break;
    case CompromiseType::kOffset:
      if (s.offset_direction.size() != dims) {
        // Uniform on the circle (2D) or the sphere (3D: the elevation's sine is uniform).
        const double a = s.offset_azimuth;
        s.offset_direction = Eigen::Vector2d(std::cos(a), std::sin(a));
        if (dims == 3) {
          std::uniform_real_distribution<double> unit(-1.0, 1.0);
          const double z = unit(rng_);
          const double r = std::sqrt(1 - z * z);
          s.offset_direction = Eigen::Vector3d(r * std::cos(a), r * std::sin(a), z);
        }
      }
      m.head(dims) += spec_.offset_m * s.offset_direction;
      break;
    case CompromiseType::kNoise: {
      std::normal_distribution<double> normal(0.0, 1.0);
      for (int i = 0; i < dims; ++i) m(i) += spec_.noise_position_m * normal(rng_);
      for (int i = dims; i < 2 * dims; ++i) m(i) += spec_.noise_velocity * normal(rng_);
      break;
    }
    case CompromiseType::kRandom: {
      std::uniform_real_distribution<double> unit(-1.0, 1.0);
      for (int i = 0; i < dims; ++i) m(i) = spec_.random_position_m * unit(rng_);
      for (int i = dims; i < 2 * dims; ++i) m(i) = spec_.random_velocity * unit(rng_);
      break;
    }
  }
  return {m, true};
}

ReceivedMessage CompromisedChannel::Deliver(int step, int sender, int receiver,
                                            const std::vector<Eigen::VectorXd>& broadcast) {
  LinkState& s = State(sender, receiver);
  if (spec_.faulty_agent && s.last_step == step) return s.last_delivery;  // same for everyone
  const Eigen::VectorXd& sent = broadcast[sender];
  // Step 0 is always clean: a freeze needs something to repeat.
  const bool bad = step > 0 && Advance(s);
  s.last_step = step;
  ReceivedMessage delivery = bad ? Corrupt(s, sent) : ReceivedMessage{sent, false};
  if (!bad) s.last_clean = sent;
  s.last_delivery = delivery;
  return delivery;
}

}  // namespace tif::sim
