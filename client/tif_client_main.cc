// tif-client: the paper's experiments through the trust service.
//
//   tif-client [--server host:port] --policy models/policy_3drones.tifp --out report/
//       [--types noise,offset,freeze,random] [--rates 0.1,0.2,0.3] [--process independent]
//       [--detectors lof] [--configurations comprehensive,temporal_only]
//       [--recoveries historical_average,trend_extrapolation] [--episodes 20]
//
// Without --server the service runs in this process (the embedded default).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_format.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/evaluation.h"
#include "client/metrics_export.h"
#include "client/report.h"
#include "common/file_io.h"

ABSL_FLAG(std::string, server, "", "trust service address; empty: run it in this process");
ABSL_FLAG(std::string, token, "", "bearer token for the service");
ABSL_FLAG(std::string, metrics_address, "127.0.0.1:9465",
          "expose per-scenario metrics here while running (empty: off)");
ABSL_FLAG(std::string, pushgateway, "", "push each scenario's metrics to this host:port");
ABSL_FLAG(std::string, policy, "models/policy_3drones.tifp", "the pre-trained policy");
ABSL_FLAG(std::string, out, "report", "report directory");
ABSL_FLAG(std::string, types, "noise,offset,freeze,random", "compromise types");
ABSL_FLAG(std::string, rates, "0.1,0.2,0.3", "compromise rates");
ABSL_FLAG(std::string, process, "independent", "independent and/or bursts (comma list)");
ABSL_FLAG(double, mean_burst_length, 10.0, "mean burst length, steps");
ABSL_FLAG(double, offset_m, 4.0, "offset compromise: bias on the position, m (two spacings)");
ABSL_FLAG(double, noise_m, 2.0, "noise compromise: position noise std, m (one spacing)");
ABSL_FLAG(double, noise_velocity, 1.0, "noise compromise: velocity noise std, m/s");
ABSL_FLAG(bool, faulty_agent, false, "a bad sender sends the same corruption to every receiver");
ABSL_FLAG(std::string, detectors, "lof", "detector kinds");
ABSL_FLAG(std::string, configurations, "comprehensive,temporal_only", "feature configurations");
ABSL_FLAG(std::string, recoveries, "historical_average,trend_extrapolation", "recovery methods");
ABSL_FLAG(int, baseline_episodes, 100, "clean episodes recorded for fitting");
ABSL_FLAG(uint64_t, baseline_seed, 200000, "seed of the first baseline episode");
ABSL_FLAG(int, episodes, 20, "evaluation episodes per arm and scenario");
ABSL_FLAG(uint64_t, first_seed, 700000, "seed of the first evaluation episode");

namespace tif::client {
namespace {

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "tif-client: %s\n", s.ToString().c_str());
  return 1;
}

std::vector<std::string> List(const std::string& flag) {
  return absl::StrSplit(flag, ',', absl::SkipEmpty());
}

int Main() {
  auto policy = sim::MappoPolicy::LoadFile(absl::GetFlag(FLAGS_policy));
  if (!policy.ok()) return Fail(policy.status());
  sim::SwarmConfig config;
  if (auto s = policy->CheckCompatible(config); !s.ok()) return Fail(s);

  std::vector<ScenarioSpec> grid;
  for (const auto& type_name : List(absl::GetFlag(FLAGS_types))) {
    auto type = sim::CompromiseTypeByName(type_name);
    if (!type.ok()) return Fail(type.status());
    for (const auto& process_name : List(absl::GetFlag(FLAGS_process))) {
      auto process = sim::CompromiseProcessByName(process_name);
      if (!process.ok()) return Fail(process.status());
      for (const auto& rate_text : List(absl::GetFlag(FLAGS_rates))) {
        double rate;
        if (!absl::SimpleAtod(rate_text, &rate)) {
          return Fail(absl::InvalidArgumentError("--rates: '" + rate_text + "' is not a number"));
        }
        for (const auto& detector : List(absl::GetFlag(FLAGS_detectors))) {
          if (auto k = DetectorKindByName(detector); !k.ok()) return Fail(k.status());
          for (const auto& configuration : List(absl::GetFlag(FLAGS_configurations))) {
            if (auto c = ConfigurationByName(configuration); !c.ok()) return Fail(c.status());
            for (const auto& recovery_name : List(absl::GetFlag(FLAGS_recoveries))) {
              auto recovery = RecoveryMethodByName(recovery_name);
              if (!recovery.ok()) return Fail(recovery.status());
              ScenarioSpec spec;
              spec.compromise.type = *type;
              spec.compromise.rate = rate;
              spec.compromise.process = *process;
              spec.compromise.mean_burst_length = absl::GetFlag(FLAGS_mean_burst_length);
              spec.compromise.faulty_agent = absl::GetFlag(FLAGS_faulty_agent);
              spec.compromise.offset_m = absl::GetFlag(FLAGS_offset_m);
              spec.compromise.noise_position_m = absl::GetFlag(FLAGS_noise_m);
              spec.compromise.noise_velocity = absl::GetFlag(FLAGS_noise_velocity);
              if (auto s = sim::ValidateCompromise(spec.compromise); !s.ok()) return Fail(s);
              spec.detector = detector;
              spec.configuration = configuration;
              spec.recovery = *recovery;
              grid.push_back(spec);
            }
          }
        }
      }
    }
  }

  std::unique_ptr<EmbeddedServer> embedded;
  std::string address = absl::GetFlag(FLAGS_server);
  if (address.empty()) {
    embedded = std::make_unique<EmbeddedServer>();
    address = embedded->address();
    std::printf("tif-client: embedded trust service on %s\n", address.c_str());
  }
  TrustClient client(address, absl::GetFlag(FLAGS_token));
  EvaluationOptions options;
  options.baseline_episodes = absl::GetFlag(FLAGS_baseline_episodes);
  options.baseline_seed = absl::GetFlag(FLAGS_baseline_seed);
  options.episodes = absl::GetFlag(FLAGS_episodes);
  options.first_seed = absl::GetFlag(FLAGS_first_seed);
  Evaluator evaluator(config, &*policy, &client, options);
  std::printf("tif-client: recording %d clean baseline episodes...\n", options.baseline_episodes);
  std::fflush(stdout);
  if (auto s = evaluator.RecordBaseline(); !s.ok()) return Fail(s);

  auto exporter = EvaluationExporter::Create(absl::GetFlag(FLAGS_metrics_address),
                                             absl::GetFlag(FLAGS_pushgateway));
  if (!exporter.ok()) return Fail(exporter.status());
  if ((*exporter)->port() > 0) {
    std::printf("tif-client: metrics on port %d/metrics\n", (*exporter)->port());
  }
  std::vector<ScenarioResult> results;
  const auto started = std::chrono::steady_clock::now();
  for (size_t i = 0; i < grid.size(); ++i) {
    auto result = evaluator.Run(grid[i]);
    if (!result.ok()) return Fail(result.status());
    if (auto s = (*exporter)->Publish(*result); !s.ok()) {
      std::fprintf(stderr, "tif-client: %s (the run goes on)\n", s.ToString().c_str());
    }
    results.push_back(*std::move(result));
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const double eta = elapsed / (i + 1) * (grid.size() - i - 1);
    const ScenarioResult& r = results.back();
    std::printf("[%zu/%zu] %-60s %d episodes: no filter %.3f m, TIF %.3f m (%+.1f%%), F1 %.3f, "
                "ETA %.0f s\n",
                i + 1, grid.size(), grid[i].Name().c_str(), options.episodes,
                r.Arm("no_filter")->mean_formation_error, r.Arm("tif")->mean_formation_error,
                r.ImprovementPercent("tif"), r.Arm("tif")->detection.f1(), eta);
    std::fflush(stdout);
  }

  ReportSettings settings;
  settings.command_line = absl::StrFormat(
      "tif-client --types %s --rates %s --process %s --detectors %s --configurations %s "
      "--recoveries %s --episodes %d --baseline_episodes %d --first_seed %d --baseline_seed %d "
      "--offset_m %g --noise_m %g --noise_velocity %g --mean_burst_length %g%s",
      absl::GetFlag(FLAGS_types), absl::GetFlag(FLAGS_rates), absl::GetFlag(FLAGS_process),
      absl::GetFlag(FLAGS_detectors), absl::GetFlag(FLAGS_configurations),
      absl::GetFlag(FLAGS_recoveries), options.episodes, options.baseline_episodes,
      options.first_seed, options.baseline_seed, absl::GetFlag(FLAGS_offset_m),
      absl::GetFlag(FLAGS_noise_m), absl::GetFlag(FLAGS_noise_velocity),
      absl::GetFlag(FLAGS_mean_burst_length), absl::GetFlag(FLAGS_faulty_agent) ? " --faulty_agent" : "");
  const std::string out = absl::GetFlag(FLAGS_out);
  if (auto s = WriteReport(out, results, settings); !s.ok()) return Fail(s);
  std::printf("\n%s\ntif-client: report in %s/report.md (CSV: %s/scenarios.csv)\n",
              HeadlineTable(results).c_str(), out.c_str(), out.c_str());
  return 0;
}

}  // namespace
}  // namespace tif::client

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("tif-client [flags]: the trust-filter evaluation grid");
  absl::ParseCommandLine(argc, argv);
  return tif::client::Main();
}
