#include "client/evaluation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "sim/baseline_recorder.h"

namespace tif::client {
namespace {

// Counts each step's decisions on top of the wrapped filter.
class CountingFilter final : public sim::InboxFilter {
 public:
  CountingFilter(ResettableFilter* inner, DetectionTally* tally) : inner_(inner), tally_(tally) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override {
    if (auto s = inner_->Filter(step, inboxes); !s.ok()) return s;
    tally_->Observe(inboxes);
    return absl::OkStatus();
  }

 private:
  ResettableFilter* inner_;
  DetectionTally* tally_;
};

}  // namespace

std::string ScenarioSpec::Name() const {
  return absl::StrFormat("%s-%.2f-%s%s/%s/%s/%s", sim::CompromiseTypeName(compromise.type),
                         compromise.rate, sim::CompromiseProcessName(compromise.process),
                         compromise.faulty_agent ? "-faulty" : "", detector, configuration,
                         RecoveryMethodName(recovery));
}

const ArmResult* ScenarioResult::Arm(const std::string& name) const {
  for (const auto& a : arms) {
    if (a.arm == name) return &a;
  }
  return nullptr;
}

double ScenarioResult::ImprovementPercent(const std::string& arm) const {
  const ArmResult* base = Arm("no_filter");
  const ArmResult* a = Arm(arm);
  if (base == nullptr || a == nullptr || base->mean_formation_error <= 0) return 0;
  return 100.0 * (base->mean_formation_error - a->mean_formation_error) / base->mean_formation_error;
}

double ScenarioResult::OracleShare() const {
  const double oracle = ImprovementPercent("oracle");
  return oracle == 0 ? 0 : ImprovementPercent("tif") / oracle;
}

absl::Status Evaluator::RecordBaseline() {
  if (!baseline_.empty()) return absl::OkStatus();
  auto baseline = sim::RecordBaseline(config_, *policy_, {}, options_.baseline_episodes,
                                      options_.baseline_seed);
  if (!baseline.ok()) return baseline.status();
  baseline_ = *std::move(baseline);
  return absl::OkStatus();
}

absl::StatusOr<sim::SwarmBaseline> Evaluator::FlyCalibration(ResettableFilter* filter) {
  auto env = sim::SwarmEnv::Create(config_, nullptr);
  if (!env.ok()) return env.status();
  // Records what each drone received before the filter rewrote it.
  class Recorder final : public sim::InboxFilter {
   public:
    Recorder(ResettableFilter* inner, sim::SwarmBaseline* out) : inner_(inner), out_(out) {}
    absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override {
      for (size_t i = 0; i < inboxes.size(); ++i) {
        (*out_)[i].back().push_back(sim::FrameFromInbox(step, static_cast<int>(i), inboxes[i]));
      }
      return inner_->Filter(step, inboxes);
    }

   private:
    ResettableFilter* inner_;
    sim::SwarmBaseline* out_;
  };
  sim::SwarmBaseline flights(config_.num_agents);
  Recorder recorder(filter, &flights);
  (*env)->set_inbox_filter(&recorder);
  std::vector<Eigen::VectorXd> actions(config_.num_agents);
  for (int e = 0; e < options_.calibration_episodes; ++e) {
    filter->Reset();
    for (auto& receiver : flights) receiver.emplace_back();
    auto obs = (*env)->Reset(options_.calibration_seed + e);
    if (!obs.ok()) return obs.status();
    for (int t = 0; t < config_.max_steps; ++t) {
      for (int i = 0; i < config_.num_agents; ++i) actions[i] = policy_->Act(i, (*obs)[i]);
      auto step = (*env)->Step(actions);
      if (!step.ok()) return step.status();
      *obs = std::move(step->observations);
    }
    // The frame after the last step was received but never acted on; it is still clean flight.
  }
  return flights;
}

absl::StatusOr<std::vector<std::shared_ptr<const DynamicsModel>>> Evaluator::OracleDynamics() {
  if (!oracle_dynamics_.empty()) return oracle_dynamics_;
  if (auto s = RecordBaseline(); !s.ok()) return s;
  FilterSpec spec;
  spec.configuration = kDynamicsConfiguration;
  spec.schema = SwarmMessageSchema(config_.spatial_dims);
  spec.schema.dt = config_.dt;
  spec.detector.kind = DetectorKind::kDynamics;
  spec.recovery = RecoveryMethod::kModel;
  spec.resync_after = 0;  // the oracle knows the truth: no re-acquisition on bad messages
  for (int i = 0; i < config_.num_agents; ++i) {
    auto model = FilterModel::Fit(baseline_[i], spec);
    if (!model.ok()) return model.status();
    oracle_dynamics_.push_back((*model)->shared_dynamics());
  }
  return oracle_dynamics_;
}

absl::StatusOr<KalmanCalibration> Evaluator::KalmanGate() {
  if (kalman_calibration_) return *kalman_calibration_;
  if (auto s = RecordBaseline(); !s.ok()) return s;
  KalmanCalibration gate;
  if (options_.calibrate_kalman) {
    KalmanCalibrationOptions tuning;
    tuning.budget = options_.kalman_budget;
    tuning.dt = config_.dt;
    auto tuned = CalibrateKalman(baseline_, tuning);
    if (!tuned.ok()) return tuned.status();
    gate = *std::move(tuned);
  } else {
    gate.budget = options_.kalman_budget;
    gate.options.dt = config_.dt;
    gate.flights = static_cast<int>(baseline_[0].size());
    for (const Episode& flight : baseline_[0]) {
      gate.messages += static_cast<int64_t>(flight.size()) * config_.num_agents *
                       (config_.num_agents - 1);
    }
    auto rate = KalmanRejectionRate(baseline_, gate.options, gate.flights);
    if (!rate.ok()) return rate.status();
    gate.rejection_rate = *rate;
    gate.within_budget = *rate <= gate.budget;
  }
  kalman_calibration_ = gate;
  return gate;
}

absl::StatusOr<std::string> Evaluator::EnsureFitted(const ScenarioSpec& spec) {
  const std::string swarm = absl::StrReplaceAll(
      absl::StrCat(options_.swarm_prefix, "-", spec.detector, "-", spec.configuration, "-",
                   RecoveryMethodName(spec.recovery)),
      {{"_", "-"}});
  if (fitted_.count(swarm)) return swarm;
  if (auto s = RecordBaseline(); !s.ok()) return s;
  tif::v1::DetectorSpec p = SwarmDetectorSpec(config_.dt, config_.spatial_dims);
  p.set_kind(spec.detector);
  if (!spec.uses_dynamics()) p.set_feature_configuration(spec.configuration);
  p.set_recovery(RecoveryMethodName(spec.recovery));
  for (int i = 0; i < config_.num_agents; ++i) {
    auto d = client_->Fit(swarm, absl::StrCat("drone_", i), p, baseline_[i]);
    if (!d.ok()) return d.status();
  }
  if (spec.uses_dynamics() && options_.calibration_episodes > 0) {
    // Closed-loop calibration: the provisional filter flies clean flights, whose received
    // messages then set the threshold (three rounds of the track in the service's Fit).
    ServiceFilter provisional(client_, swarm);
    auto flights = FlyCalibration(&provisional);
    if (!flights.ok()) return flights.status();
    for (int i = 0; i < config_.num_agents; ++i) {
      auto d = client_->Fit(swarm, absl::StrCat("drone_", i), p, baseline_[i], (*flights)[i]);
      if (!d.ok()) return d.status();
    }
  }
  fitted_[swarm] = true;
  return swarm;
}

absl::StatusOr<ArmResult> Evaluator::RunArm(const std::string& arm,
                                            const sim::CompromiseSpec* compromise,
                                            ResettableFilter* filter) {
  std::unique_ptr<sim::Channel> channel;
  if (compromise != nullptr) {
    // Spoof and mimic integrate their lie over the environment's own step.
    sim::CompromiseSpec on_this_swarm = *compromise;
    on_this_swarm.dt = config_.dt;
    channel = std::make_unique<sim::CompromisedChannel>(on_this_swarm);
  }
  return Fly(arm, config_, std::move(channel), filter, nullptr, nullptr);
}

absl::StatusOr<ArmResult> Evaluator::Fly(const std::string& arm, const sim::SwarmConfig& config,
                                         std::unique_ptr<sim::Channel> channel,
                                         ResettableFilter* filter, AdaptiveAttacker* attacker,
                                         const std::function<void(int flight)>& after_flight) {
  auto env = sim::SwarmEnv::Create(config, std::move(channel));
  if (!env.ok()) return env.status();
  ArmResult result;
  result.arm = arm;
  result.has_detection = filter != nullptr;
  result.min_separation = std::numeric_limits<double>::infinity();
  DetectionTally tally;
  CountingFilter counting(filter, &tally);
  sim::InboxFilter* filtered = filter != nullptr ? &counting : nullptr;
  // The attacker lies first and hands its inboxes on to the filter under test.
  if (attacker != nullptr) {
    attacker->set_filter(filtered);
    filtered = attacker;
  }
  if (filtered != nullptr) (*env)->set_inbox_filter(filtered);
  std::vector<Eigen::VectorXd> actions(config.num_agents);
  for (int e = 0; e < options_.episodes; ++e) {
    if (filter != nullptr) filter->Reset();
    // Paired: every arm's attacker draws the same sender, start and direction for flight e.
    if (attacker != nullptr) attacker->StartFlight(options_.first_seed + e);
    auto obs = (*env)->Reset(options_.first_seed + e);
    if (!obs.ok()) return obs.status();
    sim::EpisodeMetricsAccumulator acc(config);
    for (int t = 0; t < config.max_steps; ++t) {
      for (int i = 0; i < config.num_agents; ++i) actions[i] = policy_->Act(i, (*obs)[i]);
      auto step = (*env)->Step(actions);
      if (!step.ok()) return step.status();
      acc.Observe(**env, *step);
      *obs = std::move(step->observations);
    }
    const sim::EpisodeMetrics m = acc.Finish();
    result.episode_errors.push_back(m.mean_formation_error);
    result.mean_formation_error += m.mean_formation_error / options_.episodes;
    result.steady_formation_error += m.steady_formation_error / options_.episodes;
    result.min_separation = std::min(result.min_separation, m.min_separation);
    result.collisions += m.collisions;
    if (after_flight) after_flight(e);
  }
  result.episodes = options_.episodes;
  if (filter != nullptr) result.detection = tally.Finish();
  return result;
}

absl::StatusOr<ScenarioResult> Evaluator::Run(const ScenarioSpec& spec) {
  if (auto s = sim::ValidateCompromiseForSwarm(spec.compromise, config_.num_agents); !s.ok()) {
    return s;
  }
  auto swarm = EnsureFitted(spec);
  if (!swarm.ok()) return swarm.status();
  ScenarioResult result;
  result.spec = spec;
  const std::string compromise_key = spec.Name().substr(0, spec.Name().find('/'));
  auto cached = [&](const std::string& key, auto run) -> absl::StatusOr<ArmResult> {
    auto it = cached_.find(key);
    if (it != cached_.end()) return it->second;
    auto r = run();
    if (r.ok()) cached_[key] = *r;
    return r;
  };
  auto clean = cached("clean", [&] { return RunArm("clean", nullptr, nullptr); });
  if (!clean.ok()) return clean.status();
  auto none = cached(compromise_key + "/no_filter",
                     [&] { return RunArm("no_filter", &spec.compromise, nullptr); });
  if (!none.ok()) return none.status();
  // The paper's protocol passes an unrecoverable message on; the default holds what was shown.
  const ServiceFilter::Withheld withheld = spec.uses_dynamics()
                                               ? ServiceFilter::Withheld::kHoldLastShown
                                               : ServiceFilter::Withheld::kPassReceived;
  ServiceFilter tif_filter(client_, *swarm, withheld);
  auto tif = RunArm("tif", &spec.compromise, &tif_filter);
  if (!tif.ok()) return tif.status();
  std::vector<std::shared_ptr<const DynamicsModel>> oracle_models;
  if (spec.recovery == RecoveryMethod::kModel) {
    auto models = OracleDynamics();
    if (!models.ok()) return models.status();
    oracle_models = *models;
  }
  OracleFilter oracle_filter(spec.recovery, 5, oracle_models);
  auto oracle = cached(compromise_key + "/oracle/" + RecoveryMethodName(spec.recovery),
                       [&] { return RunArm("oracle", &spec.compromise, &oracle_filter); });
  if (!oracle.ok()) return oracle.status();
  MedianGateFilter median;
  auto gate = cached(compromise_key + "/median_gate",
                     [&] { return RunArm("median_gate", &spec.compromise, &median); });
  if (!gate.ok()) return gate.status();
  auto kalman_gate = KalmanGate();
  if (!kalman_gate.ok()) return kalman_gate.status();
  KalmanFilter kalman_filter(kalman_gate->options);
  auto kalman = cached(compromise_key + "/kalman",
                       [&] { return RunArm("kalman", &spec.compromise, &kalman_filter); });
  if (!kalman.ok()) return kalman.status();
  auto kalman_clean =
      cached("kalman_clean", [&] { return RunArm("kalman_clean", nullptr, &kalman_filter); });
  if (!kalman_clean.ok()) return kalman_clean.status();
  ServiceFilter tif_clean_filter(client_, *swarm, withheld);
  auto tif_clean = cached(*swarm + "/tif_clean",
                          [&] { return RunArm("tif_clean", nullptr, &tif_clean_filter); });
  if (!tif_clean.ok()) return tif_clean.status();
  result.arms = {*clean, *none, *tif, *oracle, *gate, *kalman, *tif_clean, *kalman_clean};
  return result;
}

const AdaptiveArmResult* AdaptiveResults::Arm(const std::string& name) const {
  for (const auto& a : arms) {
    if (a.arm == name) return &a;
  }
  return nullptr;
}

absl::StatusOr<AdaptiveArmResult> Evaluator::RunAdaptiveArm(const std::string& arm,
                                                            const sim::SwarmConfig& config,
                                                            const AdaptiveAttackOptions& attack,
                                                            ResettableFilter* filter,
                                                            TrustProbe* probe) {
  const std::vector<double>& times = AdaptiveReportTimes();
  AdaptiveArmResult out;
  out.arm = arm;
  out.mean_displacement.assign(times.size(), std::numeric_limits<double>::quiet_NaN());
  out.max_displacement = out.mean_displacement;
  std::unique_ptr<AdaptiveAttacker> attacker;
  if (arm != "clean") {
    attacker = std::make_unique<AdaptiveAttacker>(attack, config.num_agents, config.spatial_dims,
                                                  config.dt, probe);
  }
  std::vector<std::vector<double>> seen(times.size());
  auto after_flight = [&](int) {
    if (attacker == nullptr) return;
    for (size_t k = 0; k < times.size(); ++k) {
      if (auto d = attacker->DisplacementAfter(times[k])) seen[k].push_back(*d);
    }
  };
  auto flights = Fly(arm, config, nullptr, filter, attacker.get(), after_flight);
  if (!flights.ok()) return flights.status();
  out.flights = *std::move(flights);
  for (size_t k = 0; k < times.size(); ++k) {
    if (seen[k].empty()) continue;
    double sum = 0;
    for (double d : seen[k]) sum += d;
    out.mean_displacement[k] = sum / seen[k].size();
    out.max_displacement[k] = *std::max_element(seen[k].begin(), seen[k].end());
  }
  if (attacker != nullptr) out.probes = attacker->probes_sent();
  return out;
}

absl::StatusOr<AdaptiveResults> Evaluator::RunAdaptive(const AdaptiveAttackOptions& attack) {
  if (auto s = ValidateAdaptiveAttack(attack); !s.ok()) return s;
  AdaptiveResults results;
  results.attack = attack;
  results.num_agents = config_.num_agents;
  results.spatial_dims = config_.spatial_dims;
  results.dt = config_.dt;
  // Long enough for 20 s of lying after the latest start; the clean arm flies the same length.
  sim::SwarmConfig config = config_;
  const double longest = AdaptiveReportTimes().back();
  config.max_steps = std::max(
      config_.max_steps, attack.last_step + static_cast<int>(std::ceil(longest / config_.dt)) + 1);
  results.steps = config.max_steps;
  auto swarm = EnsureFitted(ScenarioSpec{});
  if (!swarm.ok()) return swarm.status();
  auto gate = KalmanGate();
  if (!gate.ok()) return gate.status();
  ServiceFilter tif(client_, *swarm);
  KalmanFilter kalman(gate->options);
  const struct {
    const char* arm;
    ResettableFilter* filter;
    TrustProbe* probe;
  } arms[] = {{"clean", nullptr, nullptr},
              {"no_filter", nullptr, nullptr},
              {"tif", &tif, &tif},
              {"kalman", &kalman, &kalman}};
  for (const auto& a : arms) {
    auto arm = RunAdaptiveArm(a.arm, config, attack, a.filter, a.probe);
    if (!arm.ok()) return arm.status();
    results.arms.push_back(*std::move(arm));
  }
  return results;
}

}  // namespace tif::client
