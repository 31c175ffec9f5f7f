#include "sim/compromise.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace tif::sim {
namespace {

constexpr CompromiseType kAllTypes[] = {
    CompromiseType::kFreeze,   CompromiseType::kOffset, CompromiseType::kNoise,
    CompromiseType::kRandom,   CompromiseType::kDrift,  CompromiseType::kAr1,
    CompromiseType::kGaussAll, CompromiseType::kReplay, CompromiseType::kSpoof,
    CompromiseType::kMimic};
constexpr CompromiseProcess kAllProcesses[] = {
    CompromiseProcess::kIndependent, CompromiseProcess::kBursts, CompromiseProcess::kTakeover};

// "a, b or c" of every name, for the errors of the parsers.
template <typename T, size_t N, typename NameOf>
std::string Alternatives(const T (&all)[N], NameOf name_of) {
  std::string out;
  for (size_t i = 0; i < N; ++i) {
    absl::StrAppend(&out, i == 0 ? "" : (i + 1 == N ? " or " : ", "), name_of(all[i]));
  }
  return out;
}

absl::Status BadField(const std::string& field, double value, const std::string& expected) {
  return absl::InvalidArgumentError(
      absl::StrCat("compromise ", field, " is ", value, ", expected ", expected));
}

// The magnitudes, which may be zero (no corruption of that part) but not negative.
absl::Status ValidateMagnitudes(const CompromiseSpec& s) {
  const std::pair<const char*, double> magnitudes[] = {
      {"offset_m", s.offset_m},
      {"noise_position_m", s.noise_position_m},
      {"noise_velocity", s.noise_velocity},
      {"random_position_m", s.random_position_m},
      {"random_velocity", s.random_velocity},
      {"drift_m_per_step", s.drift_m_per_step},
      {"ar1_position_m", s.ar1_position_m.value_or(s.noise_position_m)},
      {"spoof_velocity", s.spoof_velocity},
      {"mimic_acceleration", s.mimic_acceleration},
      {"mimic_max_velocity", s.mimic_max_velocity}};
  for (const auto& [field, value] : magnitudes) {
    if (!(value >= 0 && std::isfinite(value))) return BadField(field, value, ">= 0");
  }
  return absl::OkStatus();
}

absl::Status ValidateTakeover(const CompromiseSpec& s) {
  // Step 0 is always clean (a freeze needs something to repeat), so a takeover starts later.
  if (s.takeover_first < 1) return BadField("takeover_first", s.takeover_first, ">= 1 step");
  if (s.takeover_last <= s.takeover_first) {
    return BadField("takeover_last", s.takeover_last,
                    absl::StrCat("> takeover_first (", s.takeover_first, ")"));
  }
  if (s.takeover_senders < 1) {
    return BadField("takeover_senders", s.takeover_senders, ">= 1 sender");
  }
  return absl::OkStatus();
}

}  // namespace

std::string CompromiseTypeName(CompromiseType t) {
  switch (t) {
    case CompromiseType::kFreeze: return "freeze";
    case CompromiseType::kOffset: return "offset";
    case CompromiseType::kNoise: return "noise";
    case CompromiseType::kRandom: return "random";
    case CompromiseType::kDrift: return "drift";
    case CompromiseType::kAr1: return "ar1";
    case CompromiseType::kGaussAll: return "gauss_all";
    case CompromiseType::kReplay: return "replay";
    case CompromiseType::kSpoof: return "spoof";
    case CompromiseType::kMimic: return "mimic";
  }
  return "unknown";
}

absl::StatusOr<CompromiseType> CompromiseTypeByName(const std::string& name) {
  for (auto t : kAllTypes) {
    if (CompromiseTypeName(t) == name) return t;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown compromise type '", name,
                                                 "', expected ",
                                                 Alternatives(kAllTypes, CompromiseTypeName)));
}

std::string CompromiseProcessName(CompromiseProcess p) {
  switch (p) {
    case CompromiseProcess::kIndependent: return "independent";
    case CompromiseProcess::kBursts: return "bursts";
    case CompromiseProcess::kTakeover: return "takeover";
  }
  return "unknown";
}

absl::StatusOr<CompromiseProcess> CompromiseProcessByName(const std::string& name) {
  for (auto p : kAllProcesses) {
    if (CompromiseProcessName(p) == name) return p;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown compromise process '", name, "', expected ",
                   Alternatives(kAllProcesses, CompromiseProcessName)));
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
  if (auto m = ValidateMagnitudes(s); !m.ok()) return m;
  if (!(s.ar1_rho >= 0 && s.ar1_rho < 1)) return BadField("ar1_rho", s.ar1_rho, "[0, 1)");
  if (s.replay_delay < 1) return BadField("replay_delay", s.replay_delay, ">= 1 step");
  if (!(s.dt > 0 && std::isfinite(s.dt))) return BadField("dt", s.dt, "> 0 s");
  return ValidateTakeover(s);
}

absl::Status ValidateCompromiseForSwarm(const CompromiseSpec& s, int num_agents) {
  if (auto v = ValidateCompromise(s); !v.ok()) return v;
  if (s.process == CompromiseProcess::kTakeover && 2 * s.takeover_senders >= num_agents) {
    return absl::InvalidArgumentError(absl::StrCat(
        "takeover_senders is ", s.takeover_senders, " of a ", num_agents,
        "-drone swarm, expected fewer than half the swarm (at most ", (num_agents - 1) / 2,
        "): with half or more lying there is no majority of truth to filter against"));
  }
  return absl::OkStatus();
}

void CompromisedChannel::Reset(int num_agents, uint64_t seed) {
  rng_.seed(seed);
  states_.clear();
  history_.clear();
  taken_over_.assign(num_agents, false);
  // Only a takeover draws here, so the other processes keep their streams as they were.
  if (spec_.process == CompromiseProcess::kTakeover) DrawTakeover(num_agents);
}

void CompromisedChannel::DrawTakeover(int num_agents) {
  std::uniform_int_distribution<int> start(spec_.takeover_first, spec_.takeover_last - 1);
  takeover_step_ = start(rng_);
  // A partial Fisher-Yates shuffle: the first `senders` of a random order of the drones.
  const int senders = std::min(spec_.takeover_senders, (num_agents - 1) / 2);
  std::vector<int> order(num_agents);
  for (int i = 0; i < num_agents; ++i) order[i] = i;
  for (int i = 0; i < senders; ++i) {
    std::uniform_int_distribution<int> pick(i, num_agents - 1);
    const int j = pick(rng_);
    std::swap(order[i], order[j]);
    taken_over_[order[i]] = true;
  }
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

bool CompromisedChannel::Advance(LinkState& s, int sender, int step) {
  if (spec_.process == CompromiseProcess::kTakeover) {
    return taken_over_[sender] && step >= takeover_step_;
  }
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  if (spec_.rate <= 0) return false;
  if (spec_.process == CompromiseProcess::kIndependent) return unit(rng_) < spec_.rate;
  const double exit = 1.0 / spec_.mean_burst_length;
  const double enter = std::min(1.0, spec_.rate / ((1.0 - spec_.rate) * spec_.mean_burst_length));
  if (s.last_step >= 0) s.bad = s.bad ? unit(rng_) >= exit : unit(rng_) < enter;
  return s.bad;
}

const Eigen::VectorXd& CompromisedChannel::Direction(LinkState& s, int dims) {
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
  return s.offset_direction;
}

void CompromisedChannel::AddGrowingBias(LinkState& s, int dims, Eigen::VectorXd& m) {
  const Eigen::VectorXd& direction = Direction(s, dims);
  if (s.run_steps == 1) s.bias = Eigen::VectorXd::Zero(dims);
  if (spec_.type == CompromiseType::kDrift) {
    s.bias += spec_.drift_m_per_step * direction;
    m.head(dims) += s.bias;
    return;
  }
  // Spoof and mimic: the velocity lie, and the position it integrates to over the run.
  double speed = spec_.spoof_velocity;
  if (spec_.type == CompromiseType::kMimic) {
    speed = std::min(spec_.mimic_acceleration * s.run_steps * spec_.dt, spec_.mimic_max_velocity);
  }
  s.bias += speed * spec_.dt * direction;
  m.head(dims) += s.bias;
  m.segment(dims, dims) += speed * direction;
}

void CompromisedChannel::AddAr1(LinkState& s, int dims, Eigen::VectorXd& m) {
  const double sd = spec_.ar1_position_m.value_or(spec_.noise_position_m);
  const double rho = s.run_steps == 1 ? 0.0 : spec_.ar1_rho;
  const double innovation = sd * std::sqrt(1 - rho * rho);
  if (s.run_steps == 1) s.ar1 = Eigen::VectorXd::Zero(dims);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int i = 0; i < dims; ++i) {
    const double z = normal(rng_);
    s.ar1(i) = rho * s.ar1(i) + innovation * z;
  }
  m.head(dims) += s.ar1;
}

void CompromisedChannel::Remember(int step, int sender, const Eigen::VectorXd& sent) {
  auto& h = history_[sender];
  if (h.empty() || h.back().first != step) h.emplace_back(step, sent);
  while (h.front().first < step - spec_.replay_delay) h.pop_front();
}

ReceivedMessage CompromisedChannel::Corrupt(LinkState& s, int sender,
                                            const Eigen::VectorXd& sent) {
  Eigen::VectorXd m = sent;
  const int dims = static_cast<int>(sent.size()) / 2;  // [position, velocity]
  switch (spec_.type) {
    case CompromiseType::kFreeze:
      m = s.last_clean.size() == sent.size() ? s.last_clean : sent;
      break;
    case CompromiseType::kOffset:
      m.head(dims) += spec_.offset_m * Direction(s, dims);
      break;
    case CompromiseType::kNoise:
    case CompromiseType::kGaussAll: {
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
    case CompromiseType::kDrift:
    case CompromiseType::kSpoof:
    case CompromiseType::kMimic:
      AddGrowingBias(s, dims, m);
      break;
    case CompromiseType::kAr1:
      AddAr1(s, dims, m);
      break;
    case CompromiseType::kReplay:
      m = history_[sender].front().second;  // Remember() trimmed it to replay_delay steps back
      break;
  }
  return {m, true};
}

ReceivedMessage CompromisedChannel::Deliver(int step, int sender, int receiver,
                                            const std::vector<Eigen::VectorXd>& broadcast) {
  LinkState& s = State(sender, receiver);
  if (spec_.faulty_agent && s.last_step == step) return s.last_delivery;  // same for everyone
  const Eigen::VectorXd& sent = broadcast[sender];
  if (spec_.type == CompromiseType::kReplay) Remember(step, sender, sent);
  // Step 0 is always clean: a freeze needs something to repeat.
  const bool bad = step > 0 && Advance(s, sender, step);
  s.last_step = step;
  s.run_steps = bad ? s.run_steps + 1 : 0;
  ReceivedMessage delivery = bad ? Corrupt(s, sender, sent) : ReceivedMessage{sent, false};
  if (!bad) s.last_clean = sent;
  s.last_delivery = delivery;
  return delivery;
}

}  // namespace tif::sim
