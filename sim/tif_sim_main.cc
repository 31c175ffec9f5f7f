// tif-sim: train the MAPPO formation policy and evaluate controllers on the swarm (2D or 3D).
//
//   tif-sim train --agents 3 --steps 2000000 --seed 1 --out models/policy_3drones.tifp
//   tif-sim train --agents 10 --share_parameters --steps 1000000 --out policy_10drones.tifp
//   tif-sim train --agents 5 --dims 3 --share_parameters --out policy_5drones_3d.tifp
//   tif-sim evaluate --policy models/policy_3drones.tifp --episodes 100 --first_seed 100000
//   tif-sim fpr-report --policy models/policy_3drones.tifp --baseline_episodes 100
//   tif-sim export-features --policy models/policy_3drones.tifp --episodes 50 --out f.csv
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/file_io.h"
#include "sim/baseline_recorder.h"
#include "sim/false_positive_report.h"
#include "sim/evaluation.h"
#include "sim/mappo_policy.h"
#include "sim/mappo_trainer.h"

ABSL_FLAG(int, agents, 3, "train: number of drones (2..64); the other commands take the policy's");
ABSL_FLAG(int, dims, 2, "train: spatial dimensions, 2 (plane) or 3; the other commands take the "
          "policy's");
ABSL_FLAG(bool, share_parameters, false,
          "train: one actor and one critic for every drone, with the drone's id in their input");
ABSL_FLAG(int64_t, steps, 2'000'000, "train: environment steps");
ABSL_FLAG(uint64_t, seed, 1, "train: run seed");
ABSL_FLAG(int, epochs, 10, "train: PPO epochs per update");
ABSL_FLAG(int, episodes_per_update, 5, "train: episodes per PPO update");
ABSL_FLAG(double, lr, 5e-4, "train: Adam learning rate (actor and critic)");
ABSL_FLAG(double, entropy_coef, 0.01, "train: entropy bonus coefficient");
ABSL_FLAG(int, threads, 2, "worker threads");
ABSL_FLAG(int, log_every, 20, "train: print progress every N updates");
ABSL_FLAG(std::string, out, "policy.tifp", "train: where to write the policy");
ABSL_FLAG(std::string, policy, "", "evaluate: policy file to evaluate (empty: baselines only)");
ABSL_FLAG(int, episodes, 100, "evaluate: number of episodes");
ABSL_FLAG(bool, realism, false,
          "evaluate, fpr-report, export-features: sensor noise and acceleration limits "
          "(sim/swarm_env.h, Realistic)");
ABSL_FLAG(uint64_t, first_seed, 100000, "evaluate/export-features: seed of the first episode");
ABSL_FLAG(int, baseline_episodes, 100, "fpr-report: clean episodes recorded for fitting");
ABSL_FLAG(uint64_t, baseline_seed, 200000, "fpr-report: seed of the first baseline episode");
ABSL_FLAG(int, test_episodes, 20, "fpr-report: fresh clean episodes filtered per drone");
ABSL_FLAG(uint64_t, test_seed, 300000, "fpr-report: seed of the first fresh episode");
ABSL_FLAG(std::string, detectors, "lof,iforest,autoencoder", "fpr-report: detector kinds");
ABSL_FLAG(std::string, configurations, "all",
          "fpr-report/export-features: feature configurations (comma list, or all)");
ABSL_FLAG(double, contamination, 0.05, "fpr-report: contamination");
ABSL_FLAG(int, resync_after, tif::kResyncAfterFamilyDefault,
          "fpr-report: re-synchronise a sender after N untrusted steps (-1: the detector "
          "family's default, models/detector_defaults.h)");
ABSL_FLAG(double, lof_floor_quantile, 0.5, "fpr-report: LOF distance floor quantile");
ABSL_FLAG(double, lof_min_outlier_factor, 1.0, "fpr-report: LOF never flags below this factor");
ABSL_FLAG(double, calibration_fraction, 0.2,
          "fpr-report: share of baseline episodes held out for the threshold (0: training offset)");

namespace tif::sim {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "tif-sim: %s\n", std::string(status.ToString()).c_str());
  return 1;
}

int Train() {
  SwarmConfig config;
  config.num_agents = absl::GetFlag(FLAGS_agents);
  config.spatial_dims = absl::GetFlag(FLAGS_dims);
  MappoOptions options;
  options.share_parameters = absl::GetFlag(FLAGS_share_parameters);
  options.total_steps = absl::GetFlag(FLAGS_steps);
  options.seed = absl::GetFlag(FLAGS_seed);
  options.epochs = absl::GetFlag(FLAGS_epochs);
  options.episodes_per_update = absl::GetFlag(FLAGS_episodes_per_update);
  options.learning_rate = absl::GetFlag(FLAGS_lr);
  options.entropy_coef = absl::GetFlag(FLAGS_entropy_coef);
  options.threads = absl::GetFlag(FLAGS_threads);
  auto trainer = MappoTrainer::Create(config, options);
  if (!trainer.ok()) return Fail(trainer.status());
  const int log_every = std::max(1, absl::GetFlag(FLAGS_log_every));
  std::printf("training MAPPO: %d drones in %dD, %s, %lld steps (%d updates), seed %llu\n",
              config.num_agents, config.spatial_dims,
              options.share_parameters ? "shared actor and critic" : "one actor and critic per drone",
              static_cast<long long>(options.total_steps), (*trainer)->total_updates(),
              static_cast<unsigned long long>(options.seed));
  auto status = (*trainer)->Train([&](const TrainingProgress& p) {
    if (p.update % log_every != 0 && p.update != p.total_updates) return;
    const double eta = (p.total_updates - p.update) * p.elapsed_seconds / p.update;
    std::printf(
        "update %5d/%d  steps %8lld  return %8.2f  form.err %6.3f m  steady %6.3f m  "
        "no-coll %3.0f%%  std %.3f  %6.0f steps/s  eta %4.0f s\n",
        p.update, p.total_updates, static_cast<long long>(p.steps), p.mean_episode_return,
        p.mean_formation_error, p.steady_formation_error, 100 * p.collision_free_fraction,
        p.policy_std, p.steps_per_second, eta);
    std::fflush(stdout);
  });
  if (!status.ok()) return Fail(status);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (auto s = (*trainer)->Policy().SaveFile(out); !s.ok()) return Fail(s);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

// The swarm a command flies: the policy's size and dimension when there is a policy, the flags'
// otherwise.
SwarmConfig SwarmFor(const MappoPolicy* policy) {
  SwarmConfig config;
  if (absl::GetFlag(FLAGS_realism)) config = Realistic(config);
  if (policy != nullptr) return policy->Swarm(config);
  config.num_agents = absl::GetFlag(FLAGS_agents);
  config.spatial_dims = absl::GetFlag(FLAGS_dims);
  return config;
}

int Evaluate() {
  const std::string policy_path = absl::GetFlag(FLAGS_policy);
  std::optional<MappoPolicy> policy;
  if (!policy_path.empty()) {
    auto loaded = MappoPolicy::LoadFile(policy_path);
    if (!loaded.ok()) return Fail(loaded.status());
    policy = *std::move(loaded);
  }
  const SwarmConfig config = SwarmFor(policy ? &*policy : nullptr);
  const int episodes = absl::GetFlag(FLAGS_episodes);
  const uint64_t first_seed = absl::GetFlag(FLAGS_first_seed);
  const int threads = absl::GetFlag(FLAGS_threads);
  const ChannelFactory clean = [] { return std::make_unique<CleanChannel>(); };
  const ChannelFactory frozen = [] { return std::make_unique<FrozenAtStartChannel>(); };

  std::vector<EvaluationSummary> rows;
  auto run = [&](const Controller& c, const std::string& channel_name,
                 const ChannelFactory& channel) -> absl::Status {
    auto metrics = RunEpisodes(config, c, channel, episodes, first_seed, threads);
    if (!metrics.ok()) return metrics.status();
    rows.push_back(Summarize(c.name(), channel_name, *metrics, config.num_agents));
    return absl::OkStatus();
  };
  if (policy) {
    if (auto s = policy->CheckCompatible(config); !s.ok()) return Fail(s);
    if (auto s = run(*policy, "clean", clean); !s.ok()) return Fail(s);
    if (auto s = run(*policy, "peers frozen at t0", frozen); !s.ok()) return Fail(s);
  }
  const int dims = config.spatial_dims;
  if (auto s = run(ProportionalController(5.0, dims), "clean", clean); !s.ok()) return Fail(s);
  if (auto s = run(ZeroController(dims), "clean", clean); !s.ok()) return Fail(s);
  std::printf("%d drones in %dD, %d episodes (seeds %llu..%llu), slot spacing %.1f m\n\n",
              config.num_agents, dims, episodes, static_cast<unsigned long long>(first_seed),
              static_cast<unsigned long long>(first_seed + episodes - 1), config.spacing);
  std::fputs(FormatEvaluationTable(rows).c_str(), stdout);
  std::printf("\nsteady error = mean over the last 50 of 200 steps; min sep = mean (worst) "
              "minimum pairwise distance; no-coll = episodes without a contact < %.1f m\n",
              config.collision_distance);
  return 0;
}

absl::StatusOr<MappoPolicy> LoadPolicy() {
  if (absl::GetFlag(FLAGS_policy).empty()) {
    return absl::InvalidArgumentError("--policy is required: the policy flies the baseline");
  }
  return MappoPolicy::LoadFile(absl::GetFlag(FLAGS_policy));
}

std::vector<std::string> ConfigurationsFlag() {
  const std::string flag = absl::GetFlag(FLAGS_configurations);
  std::vector<std::string> names;
  if (flag == "all") {
    for (const auto& c : NamedConfigurations()) names.push_back(c.name);
  } else {
    names = absl::StrSplit(flag, ',', absl::SkipEmpty());
  }
  return names;
}

int FalsePositives() {
  auto policy = LoadPolicy();
  if (!policy.ok()) return Fail(policy.status());
  const SwarmConfig config = SwarmFor(&*policy);
  std::vector<DetectorKind> kinds;
  for (absl::string_view name : absl::StrSplit(absl::GetFlag(FLAGS_detectors), ',')) {
    auto kind = DetectorKindByName(std::string(name));
    if (!kind.ok()) return Fail(kind.status());
    kinds.push_back(*kind);
  }
  const std::vector<std::string> configurations = ConfigurationsFlag();
  for (const auto& c : configurations) {
    if (auto s = ConfigurationByName(c); !s.ok()) return Fail(s.status());
  }
  std::printf("recording %d baseline and %d fresh clean episodes...\n",
              absl::GetFlag(FLAGS_baseline_episodes), absl::GetFlag(FLAGS_test_episodes));
  auto baseline = RecordBaseline(config, *policy, {}, absl::GetFlag(FLAGS_baseline_episodes),
                                 absl::GetFlag(FLAGS_baseline_seed));
  if (!baseline.ok()) return Fail(baseline.status());
  auto test = RecordBaseline(config, *policy, {}, absl::GetFlag(FLAGS_test_episodes),
                             absl::GetFlag(FLAGS_test_seed));
  if (!test.ok()) return Fail(test.status());
  FilterSpec spec;
  spec.schema = SwarmMessageSchema(config.spatial_dims);
  spec.detector.contamination = absl::GetFlag(FLAGS_contamination);
  spec.calibration_fraction = absl::GetFlag(FLAGS_calibration_fraction);
  spec.detector.threads = absl::GetFlag(FLAGS_threads);
  spec.detector.lof_floor_quantile = absl::GetFlag(FLAGS_lof_floor_quantile);
  spec.resync_after = absl::GetFlag(FLAGS_resync_after);
  spec.detector.lof_min_outlier_factor = absl::GetFlag(FLAGS_lof_min_outlier_factor);
  const size_t total = kinds.size() * configurations.size();
  size_t done = 0;
  auto rows = FalsePositiveReport(*baseline, *test, spec, kinds, configurations,
                                  [&](const FalsePositiveRow& r) {
                                    std::printf("[%zu/%zu] %s %s: FPR %.2f%%\n", ++done, total,
                                                r.detector.c_str(), r.configuration.c_str(),
                                                100 * r.false_positive_rate);
                                    std::fflush(stdout);
                                  });
  if (!rows.ok()) return Fail(rows.status());
  std::printf("\nfalse-positive rate on %d fresh clean episodes (seeds from %llu), contamination "
              "%.2f, threshold calibrated on %.0f%% of %d baseline episodes held out by episode\n\n",
              absl::GetFlag(FLAGS_test_episodes),
              static_cast<unsigned long long>(absl::GetFlag(FLAGS_test_seed)),
              spec.detector.contamination, 100 * spec.calibration_fraction,
              absl::GetFlag(FLAGS_baseline_episodes));
  std::fputs(FormatFalsePositiveTable(*rows).c_str(), stdout);
  return 0;
}

// Writes the baseline feature vectors of every drone (all trusted, as at fit time) as CSV.
int ExportFeatures() {
  auto policy = LoadPolicy();
  if (!policy.ok()) return Fail(policy.status());
  const SwarmConfig config = SwarmFor(&*policy);
  const std::vector<std::string> configurations = ConfigurationsFlag();
  if (configurations.size() != 1) {
    return Fail(absl::InvalidArgumentError("export-features takes exactly one --configurations"));
  }
  auto configuration = ConfigurationByName(configurations[0]);
  if (!configuration.ok()) return Fail(configuration.status());
  auto baseline = RecordBaseline(config, *policy, {}, absl::GetFlag(FLAGS_episodes),
                                 absl::GetFlag(FLAGS_first_seed));
  if (!baseline.ok()) return Fail(baseline.status());
  auto extractor =
      FeatureExtractor::Create(*configuration, SwarmMessageSchema(config.spatial_dims),
                               config.num_agents - 1);
  if (!extractor.ok()) return Fail(extractor.status());
  std::string csv;
  int64_t rows = 0;
  for (const auto& episodes : *baseline) {
    for (const Episode& episode : episodes) {
      FeatureTracker tracker(&*extractor);
      for (const Frame& frame : episode) {
        const Eigen::MatrixXd f = tracker.Extract(frame);
        for (Eigen::Index r = 0; r < f.rows(); ++r) {
          for (Eigen::Index c = 0; c < f.cols(); ++c) {
            absl::StrAppendFormat(&csv, c == 0 ? "%.17g" : ",%.17g", f(r, c));
          }
          csv += '\n';
          ++rows;
        }
        tracker.Commit(frame, std::vector<bool>(frame.messages.size(), true));
      }
    }
  }
  if (auto s = WriteFileAtomically(absl::GetFlag(FLAGS_out), csv); !s.ok()) return Fail(s);
  std::printf("wrote %lld x %d %s feature vectors to %s\n", static_cast<long long>(rows),
              extractor->dimension(), configuration->name.c_str(),
              absl::GetFlag(FLAGS_out).c_str());
  return 0;
}

}  // namespace
}  // namespace tif::sim

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "tif-sim train|evaluate|fpr-report|export-features [flags]\n"
      "  train            trains the MAPPO policy on a clean channel and writes --out\n"
      "  evaluate         runs --policy and the reference controllers for --episodes episodes\n"
      "  fpr-report       false-positive rate of every detector and configuration on fresh\n"
      "                   clean episodes\n"
      "  export-features  writes the clean baseline's feature vectors as CSV to --out");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() != 2) {
    std::fprintf(stderr, "tif-sim: expected one command (see --help)\n");
    return 2;
  }
  const std::string command = args[1];
  if (command == "train") return tif::sim::Train();
  if (command == "evaluate") return tif::sim::Evaluate();
  if (command == "fpr-report") return tif::sim::FalsePositives();
  if (command == "export-features") return tif::sim::ExportFeatures();
  std::fprintf(stderr,
               "tif-sim: unknown command '%s', expected train, evaluate, fpr-report or "
               "export-features\n",
               command.c_str());
  return 2;
}
