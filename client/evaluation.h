// The paper's experiments (section 6) through the trust service: record a clean baseline, fit one
// detector per drone through Fit, then run every arm of a scenario on the same seeded episodes
// (differences are paired: the channel's draws happen in the same order in every arm).
//
// Arms: clean (no compromise, no filter: the floor), no_filter (compromised: the paper's
// baseline), tif (compromised, filtered by the service), oracle (ground-truth labels, same
// recovery), median_gate and kalman (plain post-hoc filters), tif_clean (TIF on a clean channel:
// its nominal cost), kalman_clean (the Kalman gate on a clean channel: its false alarms).
// The Kalman gate is tuned on the same clean baseline flights as TIF's detectors
// (CalibrateKalman, client/baseline_filters.h), once per evaluator.
#ifndef TIF_CLIENT_EVALUATION_H_
#define TIF_CLIENT_EVALUATION_H_

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/adaptive_attack.h"
#include "client/baseline_filters.h"
#include "client/detection_metrics.h"
#include "client/trust_client.h"
#include "sim/baseline_recorder.h"
#include "sim/compromise.h"
#include "sim/episode_metrics.h"
#include "sim/mappo_policy.h"

namespace tif::client {

struct ScenarioSpec {
  sim::CompromiseSpec compromise;
  std::string detector = "dynamics";
  std::string configuration = "dynamics";
  RecoveryMethod recovery = RecoveryMethod::kModel;
  bool uses_dynamics() const { return detector == "dynamics"; }
  std::string Name() const;  // e.g. "noise-0.10-independent/lof/comprehensive/historical_average"
};

struct ArmResult {
  std::string arm;
  int episodes = 0;
  double mean_formation_error = 0;
  double steady_formation_error = 0;
  double min_separation = 0;  // worst over episodes
  int collisions = 0;
  std::vector<double> episode_errors;  // per episode, for paired statistics
  DetectionCounts detection;
  bool has_detection = false;
};

struct ScenarioResult {
  ScenarioSpec spec;
  int grid_index = 0;  // position in the run's grid (client/grid.h), kept through shard + merge
  std::vector<ArmResult> arms;  // in the order of kArms
  const ArmResult* Arm(const std::string& name) const;
  // (no_filter - arm) / no_filter, percent.
  double ImprovementPercent(const std::string& arm) const;
  // Share of the oracle's improvement over no_filter that TIF captures.
  double OracleShare() const;
};

inline const std::vector<std::string>& ArmNames() {
  static const std::vector<std::string> names = {
      "clean", "no_filter", "tif", "oracle", "median_gate", "kalman", "tif_clean", "kalman_clean"};
  return names;
}

// The white-box adaptive attacker's study (client/adaptive_attack.h): how far the lie got from
// the truth, per arm, and the formation error it caused, on flights long enough for the lie to
// run 20 s whenever it starts.
inline const std::vector<double>& AdaptiveReportTimes() {
  static const std::vector<double> seconds = {5.0, 10.0, 20.0};
  return seconds;
}

struct AdaptiveArmResult {
  std::string arm;  // clean (no attack, no filter), no_filter, tif, kalman
  ArmResult flights;
  // Mean over flights of the lie's distance from the truth AdaptiveReportTimes()[k] seconds
  // into the takeover, and the largest (NaN for the clean arm).
  std::vector<double> mean_displacement;
  std::vector<double> max_displacement;
  int64_t probes = 0;  // TrustProbe calls, all flights
};

struct AdaptiveResults {
  AdaptiveAttackOptions attack;
  int num_agents = 0;
  int spatial_dims = 0;
  double dt = 0;
  int steps = 0;  // per flight
  std::vector<AdaptiveArmResult> arms;
  const AdaptiveArmResult* Arm(const std::string& name) const;
};

struct EvaluationOptions {
  int baseline_episodes = 100;
  uint64_t baseline_seed = 200000;
  int episodes = 20;            // per arm and scenario
  uint64_t first_seed = 700000;  // of the evaluation episodes
  // The dynamics detector's threshold is set on clean flights flown with the filter in the loop
  // (fresh seeds, never evaluated on): fit on the baseline, fly these, refit with them as
  // calibration episodes. 0: the held-out baseline episodes set it.
  int calibration_episodes = 20;
  uint64_t calibration_seed = 400000;
  std::string swarm_prefix = "eval";
  // The Kalman arm's levels: tuned on the baseline within this budget (true), or the fixed
  // levels of KalmanFilter::Options{} (false; their baseline rejections are still measured).
  bool calibrate_kalman = true;
  double kalman_budget = 0.01;
};

class Evaluator {
 public:
  // Not owned: both must outlive the evaluator.
  Evaluator(const sim::SwarmConfig& config, const sim::MappoPolicy* policy, TrustClient* client,
            EvaluationOptions options)
      : config_(config), policy_(policy), client_(client), options_(options) {}

  // Records the clean baseline (once; later calls reuse it).
  absl::Status RecordBaseline();
  // INVALID_ARGUMENT, before anything is fitted, when the compromise is invalid for this swarm
  // (sim::ValidateCompromiseForSwarm). The channel steps at the swarm's dt, whatever the spec's.
  absl::StatusOr<ScenarioResult> Run(const ScenarioSpec& spec);
  const sim::SwarmConfig& config() const { return config_; }
  // The Kalman gate's levels and how they were set; empty until the first Run (or
  // KalmanGate()) has tuned it.
  const std::optional<KalmanCalibration>& kalman_calibration() const {
    return kalman_calibration_;
  }
  // Tunes the Kalman gate on the baseline (once; records the baseline if needed).
  absl::StatusOr<KalmanCalibration> KalmanGate();
  // The adaptive attacker against no filter, the default detector (fitted and calibrated as in
  // Run) and the tuned Kalman gate, on options().episodes paired flights, beside clean flights
  // of the same length. INVALID_ARGUMENT for options ValidateAdaptiveAttack refuses.
  absl::StatusOr<AdaptiveResults> RunAdaptive(const AdaptiveAttackOptions& attack);

 private:
  absl::StatusOr<std::string> EnsureFitted(const ScenarioSpec& spec);
  // Clean flights with `filter` in the loop; per receiver, the frames it received.
  absl::StatusOr<sim::SwarmBaseline> FlyCalibration(ResettableFilter* filter);
  // Receiver i's dynamics model fitted in-process on the same baseline (the oracle's recovery).
  absl::StatusOr<std::vector<std::shared_ptr<const DynamicsModel>>> OracleDynamics();
  absl::StatusOr<ArmResult> RunArm(const std::string& arm, const sim::CompromiseSpec* compromise,
                                   ResettableFilter* filter);
  // Flies options_.episodes flights of `config` (seeds from first_seed) with `filter` (may be
  // null) between the channel and the policy, and `attacker` (may be null) before the filter.
  absl::StatusOr<ArmResult> Fly(const std::string& arm, const sim::SwarmConfig& config,
                                std::unique_ptr<sim::Channel> channel, ResettableFilter* filter,
                                AdaptiveAttacker* attacker,
                                const std::function<void(int flight)>& after_flight);
  absl::StatusOr<AdaptiveArmResult> RunAdaptiveArm(const std::string& arm,
                                                   const sim::SwarmConfig& config,
                                                   const AdaptiveAttackOptions& attack,
                                                   ResettableFilter* filter, TrustProbe* probe);

  sim::SwarmConfig config_;
  const sim::MappoPolicy* policy_;
  TrustClient* client_;
  EvaluationOptions options_;
  sim::SwarmBaseline baseline_;
  std::vector<std::shared_ptr<const DynamicsModel>> oracle_dynamics_;
  std::optional<KalmanCalibration> kalman_calibration_;
  std::map<std::string, bool> fitted_;  // swarm id -> fitted
  std::map<std::string, ArmResult> cached_;  // arms that do not depend on the whole scenario
};

}  // namespace tif::client

#endif  // TIF_CLIENT_EVALUATION_H_
