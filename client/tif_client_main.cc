// tif-client: the paper's experiments through the trust service.
//
//   tif-client [--server host:port] --policy models/policy_3drones.tifp --out report/
//       [--types noise,offset,freeze,random] [--rates 0.1,0.2,0.3] [--process independent]
//       (types also drift, ar1, gauss_all, replay, spoof, mimic; processes also bursts, takeover)
//       [--detectors lof] [--configurations comprehensive,temporal_only]
//       [--recoveries historical_average,trend_extrapolation] [--episodes 20]
//
// Without --server the service runs in this process (the embedded default). Flags can come from
// a config file with --flagfile=FILE (one --flag=value per line; client/configs/ has examples).
// --shard i/n runs one interleaved slice of the grid; --merge DIR,DIR,... combines the shards'
// report directories into one report (the same as the unsharded run's).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/evaluation.h"
#include "client/grid.h"
#include "client/metrics_export.h"
#include "client/report.h"
#include "client/results_io.h"
#include "client/run.h"
#include "common/channel_security.h"
#include "common/file_io.h"
#include "server/embedded_server.h"

ABSL_FLAG(std::string, server, "", "trust service address; empty: run it in this process");
// The token: --token or --token_file (not both), else TIF_TOKEN (common/channel_security.h).
ABSL_FLAG(std::string, token, "",
          "bearer token for the service (visible in process lists: prefer --token_file or "
          "TIF_TOKEN); wins over TIF_TOKEN");
ABSL_FLAG(std::string, token_file, "",
          "file whose first line is the bearer token; wins over TIF_TOKEN");
ABSL_FLAG(std::string, tls_ca, "", "PEM CA that verifies the server: TLS to --server");
ABSL_FLAG(std::string, tls_cert, "", "PEM client certificate for mutual TLS (with --tls_key)");
ABSL_FLAG(std::string, tls_key, "", "PEM key of --tls_cert");
ABSL_FLAG(std::string, metrics_address, "127.0.0.1:9465",
          "expose per-scenario metrics here while running (empty: off)");
ABSL_FLAG(std::string, pushgateway, "", "push each scenario's metrics to this host:port");
ABSL_FLAG(std::string, policy, "models/policy_3drones.tifp", "the pre-trained policy");
ABSL_FLAG(std::string, out, "report", "report directory");
ABSL_FLAG(std::string, types, "noise,offset,freeze,random",
          "compromise types: noise, offset, freeze, random, drift, ar1, gauss_all, replay, spoof, "
          "mimic (comma list)");
ABSL_FLAG(std::string, rates, "0.1,0.2,0.3", "compromise rates");
ABSL_FLAG(std::string, process, "independent",
          "compromise processes: independent, bursts, takeover (comma list; a takeover ignores "
          "--rates)");
ABSL_FLAG(double, mean_burst_length, 10.0, "mean burst length, steps");
ABSL_FLAG(double, offset_m, 4.0, "offset compromise: bias on the position, m (two spacings)");
ABSL_FLAG(double, noise_m, 2.0, "noise compromise: position noise std, m (one spacing)");
ABSL_FLAG(double, noise_velocity, 1.0, "noise compromise: velocity noise std, m/s");
ABSL_FLAG(bool, faulty_agent, false, "a bad sender sends the same corruption to every receiver");
ABSL_FLAG(double, drift_m_per_step, 0.03, "drift compromise: position bias growth per step, m");
ABSL_FLAG(double, ar1_rho, 0.9, "ar1 compromise: lag-1 correlation of the position noise");
ABSL_FLAG(double, ar1_m, -1.0, "ar1 compromise: stationary position noise std, m (< 0: --noise_m)");
ABSL_FLAG(int, replay_delay, 20, "replay compromise: how many steps old the replayed message is");
ABSL_FLAG(double, spoof_velocity, 0.3, "spoof compromise: velocity bias, m/s");
ABSL_FLAG(double, mimic_acceleration, 0.2, "mimic compromise: ramp of the velocity bias, m/s^2");
ABSL_FLAG(double, mimic_max_velocity, 0.6, "mimic compromise: ceiling of the velocity bias, m/s");
ABSL_FLAG(int, takeover_first, 30, "takeover process: earliest step a takeover starts");
ABSL_FLAG(int, takeover_last, 120, "takeover process: the takeover starts before this step");
ABSL_FLAG(int, takeover_senders, 1,
          "takeover process: senders taken over at once (fewer than half the swarm)");
ABSL_FLAG(bool, adaptive, false,
          "run the white-box adaptive attacker's study instead of the grid (report: "
          "adaptive.md): one taken-over sender, from a step in [--takeover_first, "
          "--takeover_last), lying as far as the filter still trusts, against no filter, TIF "
          "and the Kalman gate, --episodes flights");
ABSL_FLAG(double, adaptive_max_rate, 2.0,
          "adaptive attacker: the fastest its lie may run away from the truth, m/s");
ABSL_FLAG(int, adaptive_probes, 8, "adaptive attacker: trust probes per step");
ABSL_FLAG(std::string, detectors, "dynamics",
          "detector kinds: dynamics (the default), lof, iforest, autoencoder");
ABSL_FLAG(std::string, configurations, "comprehensive",
          "feature configurations of the feature detectors (the dynamics detector has its own)");
ABSL_FLAG(std::string, recoveries, "model",
          "recovery methods (model: the dynamics detector's track; feature detectors skip it)");
ABSL_FLAG(bool, realism, false,
          "sensor noise (0.05 m, 0.05 m/s) and accelerations up to 4 m/s^2 (sim/swarm_env.h)");
ABSL_FLAG(int, calibration_episodes, 20,
          "dynamics detector: clean flights with the filter in the loop that set its threshold");
ABSL_FLAG(bool, kalman_calibration, true,
          "tune the Kalman arm's gate on the baseline (false: its fixed levels, acceleration "
          "2 m/s^2, position 0.05 m, velocity 0.1 m/s)");
ABSL_FLAG(double, kalman_budget, 0.01,
          "share of the baseline's messages the tuned Kalman gate may reject (TIF's budget)");
ABSL_FLAG(int, baseline_episodes, 100, "clean episodes recorded for fitting");
ABSL_FLAG(uint64_t, baseline_seed, 200000, "seed of the first baseline episode");
ABSL_FLAG(int, episodes, 20, "evaluation episodes per arm and scenario");
ABSL_FLAG(uint64_t, first_seed, 700000, "seed of the first evaluation episode");
ABSL_FLAG(std::string, shard, "", "run only slice i/n of the grid (scenario j when j mod n = i)");
ABSL_FLAG(std::string, merge, "",
          "instead of running: merge these shard report directories (comma list) into --out");
ABSL_FLAG(std::string, compare, "",
          "instead of running: the targets of these report directories (comma list, e.g. one per "
          "swarm size or dimension) side by side");

namespace tif::client {
namespace {

using server::EmbeddedServer;

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "tif-client: %s\n", s.ToString().c_str());
  return 1;
}

// The flags of the kinds and the process added later, all of them, so the line repeats the run
// whichever kinds it names.
std::string LaterCompromiseFlags(const sim::CompromiseSpec& c) {
  return absl::StrFormat(
      " --drift_m_per_step %g --ar1_rho %g --ar1_m %g --replay_delay %d --spoof_velocity %g "
      "--mimic_acceleration %g --mimic_max_velocity %g --takeover_first %d --takeover_last %d "
      "--takeover_senders %d",
      c.drift_m_per_step, c.ar1_rho, c.ar1_position_m.value_or(-1.0), c.replay_delay,
      c.spoof_velocity, c.mimic_acceleration, c.mimic_max_velocity, c.takeover_first,
      c.takeover_last, c.takeover_senders);
}

// The Kalman arm's flags when they differ from the defaults (earlier runs' lines stay as they
// were).
std::string KalmanFlags(const EvaluationOptions& options) {
  std::string out;
  if (!options.calibrate_kalman) out += " --kalman_calibration=false";
  if (options.kalman_budget != 0.01) {
    out += absl::StrFormat(" --kalman_budget %g", options.kalman_budget);
  }
  return out;
}

// Everything that determines the results, so the report can say how to repeat the run (the
// shard is left out: every shard of a run records the same line).
std::string RepeatCommand(const GridOptions& grid, const EvaluationOptions& options) {
  const sim::CompromiseSpec& c = grid.compromise;
  return absl::StrFormat(
      "tif-client --policy %s --types %s --rates %s --process %s --detectors %s --configurations %s "
      "--recoveries %s --episodes %d --baseline_episodes %d --first_seed %d --baseline_seed %d "
      "--offset_m %g --noise_m %g --noise_velocity %g --mean_burst_length %g "
      "--calibration_episodes %d%s%s%s%s",
      absl::GetFlag(FLAGS_policy), grid.types, grid.rates, grid.processes, grid.detectors,
      grid.configurations,
      grid.recoveries, options.episodes, options.baseline_episodes, options.first_seed,
      options.baseline_seed, c.offset_m, c.noise_position_m, c.noise_velocity,
      c.mean_burst_length, options.calibration_episodes, c.faulty_agent ? " --faulty_agent" : "",
      absl::GetFlag(FLAGS_realism) ? " --realism" : "", LaterCompromiseFlags(c),
      KalmanFlags(options));
}

// The compromise parameters of the flags shared by every scenario of the grid, on a swarm
// stepping dt seconds.
sim::CompromiseSpec CompromiseFromFlags(double dt) {
  sim::CompromiseSpec c;
  c.mean_burst_length = absl::GetFlag(FLAGS_mean_burst_length);
  c.faulty_agent = absl::GetFlag(FLAGS_faulty_agent);
  c.offset_m = absl::GetFlag(FLAGS_offset_m);
  c.noise_position_m = absl::GetFlag(FLAGS_noise_m);
  c.noise_velocity = absl::GetFlag(FLAGS_noise_velocity);
  c.drift_m_per_step = absl::GetFlag(FLAGS_drift_m_per_step);
  c.ar1_rho = absl::GetFlag(FLAGS_ar1_rho);
  if (absl::GetFlag(FLAGS_ar1_m) >= 0) c.ar1_position_m = absl::GetFlag(FLAGS_ar1_m);
  c.replay_delay = absl::GetFlag(FLAGS_replay_delay);
  c.spoof_velocity = absl::GetFlag(FLAGS_spoof_velocity);
  c.mimic_acceleration = absl::GetFlag(FLAGS_mimic_acceleration);
  c.mimic_max_velocity = absl::GetFlag(FLAGS_mimic_max_velocity);
  c.dt = dt;
  c.takeover_first = absl::GetFlag(FLAGS_takeover_first);
  c.takeover_last = absl::GetFlag(FLAGS_takeover_last);
  c.takeover_senders = absl::GetFlag(FLAGS_takeover_senders);
  return c;
}

// Every scenario against the swarm it will fly, before any baseline is recorded.
absl::Status ValidateForSwarm(const std::vector<ScenarioSpec>& grid, int num_agents) {
  for (const ScenarioSpec& spec : grid) {
    if (auto s = sim::ValidateCompromiseForSwarm(spec.compromise, num_agents); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(spec.Name(), ": ", s.message()));
    }
  }
  return absl::OkStatus();
}

// The results in the report directory `dir`.
absl::StatusOr<EvaluationResults> LoadResults(const std::string& dir) {
  const std::string path = dir + "/scenarios.json";
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ResultsFromJson(*text, path);
}

int Merge(const std::string& dirs, const std::string& out) {
  std::vector<EvaluationResults> shards;
  const std::vector<std::string> list = absl::StrSplit(dirs, ',', absl::SkipEmpty());
  for (const std::string& dir : list) {
    auto results = LoadResults(dir);
    if (!results.ok()) return Fail(results.status());
    shards.push_back(*std::move(results));
  }
  auto merged = MergeShards(shards);
  if (!merged.ok()) return Fail(merged.status());
  if (auto s = WriteReport(out, *merged); !s.ok()) return Fail(s);
  std::printf("%s\n%s\ntif-client: merged %zu shards (%zu scenarios) into %s/report.md\n",
              TargetsTable(merged->scenarios).c_str(), HeadlineTable(merged->scenarios).c_str(),
              shards.size(), merged->scenarios.size(), out.c_str());
  return 0;
}

// Prints the targets of whole runs side by side (one row per run and method).
int Compare(const std::string& dirs) {
  std::vector<EvaluationResults> runs;
  const std::vector<std::string> list = absl::StrSplit(dirs, ',', absl::SkipEmpty());
  for (const std::string& dir : list) {
    auto results = LoadResults(dir);
    if (!results.ok()) return Fail(results.status());
    if (results->shard.count > 1) {
      return Fail(absl::InvalidArgumentError(absl::StrCat(
          dir, " holds shard ", results->shard.index, "/", results->shard.count,
          " of a run: merge the shards first (--merge), then compare the whole run")));
    }
    std::printf("%s: %d drones in %dD, %zu scenarios (%s)\n", dir.c_str(), results->num_agents,
                results->spatial_dims, results->scenarios.size(), results->command_line.c_str());
    runs.push_back(*std::move(results));
  }
  std::printf("\n%s", CompareTable(runs).c_str());
  return 0;
}

GridOptions GridOptionsFromFlags(double dt) {
  GridOptions grid_options;
  grid_options.types = absl::GetFlag(FLAGS_types);
  grid_options.processes = absl::GetFlag(FLAGS_process);
  grid_options.rates = absl::GetFlag(FLAGS_rates);
  grid_options.detectors = absl::GetFlag(FLAGS_detectors);
  grid_options.configurations = absl::GetFlag(FLAGS_configurations);
  grid_options.recoveries = absl::GetFlag(FLAGS_recoveries);
  grid_options.compromise = CompromiseFromFlags(dt);
  return grid_options;
}

absl::StatusOr<EvaluationOptions> EvaluationOptionsFromFlags() {
  EvaluationOptions options;
  options.baseline_episodes = absl::GetFlag(FLAGS_baseline_episodes);
  options.baseline_seed = absl::GetFlag(FLAGS_baseline_seed);
  options.episodes = absl::GetFlag(FLAGS_episodes);
  options.first_seed = absl::GetFlag(FLAGS_first_seed);
  options.calibration_episodes = absl::GetFlag(FLAGS_calibration_episodes);
  options.calibrate_kalman = absl::GetFlag(FLAGS_kalman_calibration);
  options.kalman_budget = absl::GetFlag(FLAGS_kalman_budget);
  if (!(options.kalman_budget > 0 && options.kalman_budget < 1)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--kalman_budget %g (expected in (0, 1))", options.kalman_budget));
  }
  if (options.episodes < 1 || options.baseline_episodes < 2) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--episodes %d, --baseline_episodes %d (expected at least 1 and 2)", options.episodes,
        options.baseline_episodes));
  }
  return options;
}

// A client of --server, or (no --server) of a trust service embedded in this process, which
// `embedded` then holds.
absl::StatusOr<std::unique_ptr<TrustClient>> ConnectFromFlags(
    std::unique_ptr<EmbeddedServer>& embedded) {
  std::string address = absl::GetFlag(FLAGS_server);
  if (address.empty()) {
    embedded = std::make_unique<EmbeddedServer>();
    address = embedded->address();
    std::printf("tif-client: embedded trust service on %s\n", address.c_str());
  }
  auto token = ResolveToken(absl::GetFlag(FLAGS_token_file), absl::GetFlag(FLAGS_token));
  if (!token.ok()) return token.status();
  // The embedded server speaks plaintext on loopback; TLS is for --server.
  ChannelSecurity security{absl::GetFlag(FLAGS_tls_ca), absl::GetFlag(FLAGS_tls_cert),
                           absl::GetFlag(FLAGS_tls_key)};
  if (embedded != nullptr) security = {};
  auto credentials = ChannelCredentialsFor(security);
  if (!credentials.ok()) return credentials.status();
  return std::make_unique<TrustClient>(address, *token, RetryPolicy{}, *credentials);
}

// One line per scenario done, with the time the rest should take at this pace.
void PrintProgress(const ScenarioResult& r, size_t done, size_t total, int episodes,
                   double elapsed) {
  const double eta = elapsed / done * (total - done);
  std::printf("[%zu/%zu] %-60s rate %.2f, %d episodes: no filter %.3f m, TIF %.3f m (%+.1f%%), "
              "F1 %.3f, ETA %.0f s\n",
              done, total, r.spec.Name().c_str(), r.spec.compromise.rate, episodes,
              r.Arm("no_filter")->mean_formation_error, r.Arm("tif")->mean_formation_error,
              r.ImprovementPercent("tif"), r.Arm("tif")->detection.f1(), eta);
  std::fflush(stdout);
}

// The adaptive attacker's study (--adaptive) on the fitted default detector.
int Adaptive(Evaluator& evaluator, const sim::CompromiseSpec& takeover,
             const EvaluationOptions& options, const std::string& out) {
  AdaptiveAttackOptions attack;
  attack.max_rate = absl::GetFlag(FLAGS_adaptive_max_rate);
  attack.probes = absl::GetFlag(FLAGS_adaptive_probes);
  attack.first_step = takeover.takeover_first;
  attack.last_step = takeover.takeover_last;
  if (auto s = ValidateAdaptiveAttack(attack); !s.ok()) return Fail(s);
  std::printf("tif-client: adaptive attacker, %d flights per arm (clean, no filter, TIF, Kalman "
              "gate)...\n", options.episodes);
  std::fflush(stdout);
  auto results = evaluator.RunAdaptive(attack);
  if (!results.ok()) return Fail(results.status());
  const std::string command = absl::StrFormat(
      "tif-client --adaptive --policy %s%s --episodes %d --baseline_episodes %d --first_seed %d "
      "--baseline_seed %d --calibration_episodes %d --takeover_first %d --takeover_last %d "
      "--adaptive_max_rate %g --adaptive_probes %d%s",
      absl::GetFlag(FLAGS_policy), absl::GetFlag(FLAGS_realism) ? " --realism" : "",
      options.episodes, options.baseline_episodes, options.first_seed, options.baseline_seed,
      options.calibration_episodes, attack.first_step, attack.last_step, attack.max_rate,
      attack.probes, KalmanFlags(options));
  if (auto s = WriteAdaptiveReport(out, *results, command); !s.ok()) return Fail(s);
  std::printf("\n%s\ntif-client: report in %s/adaptive.md (%s/adaptive.json)\n",
              AdaptiveTable(*results).c_str(), out.c_str(), out.c_str());
  return 0;
}

// The grid (or this shard's slice of it), exported and reported as each scenario lands.
int Grid(Evaluator& evaluator, const std::vector<ScenarioSpec>& grid, Shard shard,
         const GridOptions& grid_options, const EvaluationOptions& options,
         const std::string& out) {
  auto exporter = EvaluationExporter::Create(absl::GetFlag(FLAGS_metrics_address),
                                             absl::GetFlag(FLAGS_pushgateway));
  if (!exporter.ok()) return Fail(exporter.status());
  if ((*exporter)->port() > 0) {
    std::printf("tif-client: metrics on port %d/metrics\n", (*exporter)->port());
  }
  if (shard.count > 1) {
    std::printf("tif-client: shard %d/%d of a grid of %zu scenarios\n", shard.index,
                shard.count, grid.size());
  }
  const auto started = std::chrono::steady_clock::now();
  auto on_done = [&](const ScenarioResult& r, size_t done, size_t total) {
    if (auto s = (*exporter)->Publish(r); !s.ok()) {
      std::fprintf(stderr, "tif-client: %s (the run goes on)\n", s.ToString().c_str());
    }
    PrintProgress(r, done, total, options.episodes,
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
  };
  auto run = RunGrid(evaluator, grid, shard, RepeatCommand(grid_options, options), on_done);
  if (!run.ok()) return Fail(run.status());
  if (auto s = WriteReport(out, *run); !s.ok()) return Fail(s);
  std::printf("\n%s\nThe Kalman gate: %s\n%s\ntif-client: report in %s/report.md (CSV: "
              "%s/scenarios.csv, figures: %s/fig*.svg)\n",
              TargetsTable(run->scenarios).c_str(), KalmanGateSection(*run).c_str(),
              HeadlineTable(run->scenarios).c_str(),
              out.c_str(), out.c_str(), out.c_str());
  return 0;
}

int Main() {
  const std::string out = absl::GetFlag(FLAGS_out);
  if (!absl::GetFlag(FLAGS_merge).empty()) return Merge(absl::GetFlag(FLAGS_merge), out);
  if (!absl::GetFlag(FLAGS_compare).empty()) return Compare(absl::GetFlag(FLAGS_compare));

  auto policy = sim::MappoPolicy::LoadFile(absl::GetFlag(FLAGS_policy));
  if (!policy.ok()) return Fail(policy.status());
  // The swarm is the policy's: its file says how many drones it flies and in how many dimensions.
  sim::SwarmConfig config = policy->Swarm();
  if (absl::GetFlag(FLAGS_realism)) config = sim::Realistic(config);
  if (auto s = policy->CheckCompatible(config); !s.ok()) return Fail(s);

  const GridOptions grid_options = GridOptionsFromFlags(config.dt);
  auto grid = BuildGrid(grid_options);
  if (!grid.ok()) return Fail(grid.status());
  if (auto s = ValidateForSwarm(*grid, config.num_agents); !s.ok()) return Fail(s);
  auto shard = ParseShard(absl::GetFlag(FLAGS_shard));
  if (!shard.ok()) return Fail(shard.status());

  auto evaluation_options = EvaluationOptionsFromFlags();
  if (!evaluation_options.ok()) return Fail(evaluation_options.status());
  const EvaluationOptions& options = *evaluation_options;

  std::unique_ptr<EmbeddedServer> embedded;
  auto client = ConnectFromFlags(embedded);
  if (!client.ok()) return Fail(client.status());
  Evaluator evaluator(config, &*policy, client->get(), options);
  std::printf("tif-client: %d drones in %dD (the policy's swarm), recording %d clean baseline "
              "episodes...\n", config.num_agents, config.spatial_dims, options.baseline_episodes);
  std::fflush(stdout);
  if (auto s = evaluator.RecordBaseline(); !s.ok()) return Fail(s);

  if (absl::GetFlag(FLAGS_adaptive)) {
    return Adaptive(evaluator, grid_options.compromise, options, out);
  }

  return Grid(evaluator, *grid, *shard, grid_options, options, out);
}

}  // namespace
}  // namespace tif::client

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("tif-client [flags]: the trust-filter evaluation grid");
  absl::ParseCommandLine(argc, argv);
  return tif::client::Main();
}
