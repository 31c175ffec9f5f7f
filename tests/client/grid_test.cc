// The grid, shards and their merge, the lossless results file and the report's figures.
#include <filesystem>

#include "client/grid.h"
#include "client/plots.h"
#include "client/report.h"
#include "client/results_io.h"
#include "client/run.h"
#include "common/file_io.h"
#include "server/embedded_server.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace tif::client {
namespace {

using server::EmbeddedServer;

using ::testing::HasSubstr;

TEST(GridTest, NestsTypesProcessesRatesDetectorsConfigurationsRecoveries) {
  GridOptions o;
  o.types = "noise,freeze";
  o.processes = "independent,bursts";
  o.rates = "0.1,0.3";
  o.detectors = "lof";
  o.configurations = "comprehensive,temporal_only";
  o.recoveries = "historical_average";
  o.compromise.offset_m = 3.0;
  auto grid = BuildGrid(o);
  ASSERT_TRUE(grid.ok()) << grid.status();
  ASSERT_EQ(grid->size(), 16u);
  EXPECT_EQ((*grid)[0].Name(), "noise-0.10-independent/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[1].Name(), "noise-0.10-independent/lof/temporal_only/historical_average");
  EXPECT_EQ((*grid)[2].Name(), "noise-0.30-independent/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[4].Name(), "noise-0.10-bursts/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[8].Name(), "freeze-0.10-independent/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[15].compromise.offset_m, 3.0);  // magnitudes carried to every scenario
}

// The later kinds parse, and a takeover (which draws no rate) comes once per type at rate 0.
TEST(GridTest, TakeoverScenariosComeOncePerTypeWithoutARate) {
  GridOptions o;
  o.types = "drift,ar1,gauss_all,replay,spoof,mimic";
  o.processes = "bursts,takeover";
  o.rates = "0.1,0.3";
  o.detectors = "lof";
  o.configurations = "comprehensive";
  o.recoveries = "historical_average";
  o.compromise.takeover_senders = 2;
  auto grid = BuildGrid(o);
  ASSERT_TRUE(grid.ok()) << grid.status();
  ASSERT_EQ(grid->size(), 6u * 3u);
  EXPECT_EQ((*grid)[0].Name(), "drift-0.10-bursts/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[1].Name(), "drift-0.30-bursts/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[2].Name(), "drift-0.00-takeover/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[17].Name(), "mimic-0.00-takeover/lof/comprehensive/historical_average");
  EXPECT_EQ((*grid)[17].compromise.takeover_senders, 2);
  o.compromise.takeover_last = 10;  // before takeover_first
  EXPECT_THAT(std::string(BuildGrid(o).status().message()), HasSubstr("takeover_last"));
}

TEST(GridTest, BadListsNameTheFlagAndTheEntry) {
  const std::vector<std::pair<GridOptions, std::string>> cases = [] {
    std::vector<std::pair<GridOptions, std::string>> c;
    GridOptions o;
    o.types = "noise,jam";
    c.push_back({o, "types"});
    o = {};
    o.rates = "0.1,lots";
    c.push_back({o, "'lots' is not a number"});
    o = {};
    o.rates = "1.5";
    c.push_back({o, "rate"});
    o = {};
    o.detectors = "svm";
    c.push_back({o, "detectors"});
    o = {};
    o.detectors = "lof";  // the dynamics detector has a configuration of its own
    o.configurations = "everything";
    c.push_back({o, "configurations"});
    o = {};
    o.recoveries = "";
    c.push_back({o, "recoveries: empty list"});
    o = {};
    o.processes = "poisson";
    c.push_back({o, "process"});
    return c;
  }();
  for (const auto& [options, expected] : cases) {
    auto grid = BuildGrid(options);
    ASSERT_FALSE(grid.ok()) << expected;
    EXPECT_EQ(grid.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(grid.status().message()), HasSubstr(expected));
  }
}

TEST(GridTest, ShardsPartitionTheGrid) {
  auto shard = ParseShard("1/3");
  ASSERT_TRUE(shard.ok());
  EXPECT_TRUE(shard->Owns(1));
  EXPECT_TRUE(shard->Owns(4));
  EXPECT_FALSE(shard->Owns(3));
  EXPECT_EQ(ParseShard("")->count, 1);
  for (const char* bad : {"3/3", "-1/2", "1", "a/b", "1/0", "0/2/3"}) {
    EXPECT_EQ(ParseShard(bad).status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
}

// A run of `n` fake scenarios for the given shard (results_io needs no simulation).
EvaluationResults FakeShard(int grid_size, Shard shard) {
  EvaluationResults run;
  run.command_line = "tif-client --episodes 1";
  run.grid_size = grid_size;
  run.shard = shard;
  for (int j = 0; j < grid_size; ++j) {
    if (!shard.Owns(j)) continue;
    ScenarioResult r;
    r.grid_index = j;
    r.spec.compromise.rate = 0.1 * (j + 1);
    for (const auto& name : ArmNames()) {
      ArmResult a;
      a.arm = name;
      a.episodes = 1;
      a.mean_formation_error = 0.1 + 0.01 * j + (name == "no_filter" ? 0.05 : 0.0);
      a.episode_errors = {a.mean_formation_error};
      a.has_detection = name == "tif" || name == "tif_clean";
      a.detection.true_positives = j;
      a.detection.false_positives = 1;
      r.arms.push_back(a);
    }
    run.scenarios.push_back(r);
  }
  return run;
}

TEST(ResultsIoTest, RoundTripsLosslesslyAndRejectsOtherFiles) {
  EvaluationResults run = FakeShard(3, {});
  run.scenarios[1].arms[2].mean_formation_error = 0.1 + 1e-15;  // needs all 17 digits
  const std::string json = ResultsToJson(run);
  auto back = ResultsFromJson(json, "run.json");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(ResultsToJson(*back), json);
  EXPECT_EQ(back->scenarios[1].arms[2].mean_formation_error, 0.1 + 1e-15);
  for (const char* bad : {"", "[]", "{\"format\": \"other/1\"}", "{\"format\": 3}"}) {
    auto r = ResultsFromJson(bad, "bad.json");
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_THAT(std::string(r.status().message()), HasSubstr("bad.json"));
  }
}

// The swarm a run flew is recorded; files written before it was are read as 3 drones in 2D.
TEST(ResultsIoTest, TheSwarmIsRecordedAndTheCompareTableShowsIt) {
  EvaluationResults run = FakeShard(2, {});
  run.num_agents = 5;
  run.spatial_dims = 3;
  auto back = ResultsFromJson(ResultsToJson(run), "run.json");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->num_agents, 5);
  EXPECT_EQ(back->spatial_dims, 3);
  nlohmann::json old_file = nlohmann::json::parse(ResultsToJson(FakeShard(2, {})));
  ASSERT_EQ(old_file.erase("swarm"), 1u);
  auto old = ResultsFromJson(old_file.dump(), "old.json");
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ(old->num_agents, 3);
  EXPECT_EQ(old->spatial_dims, 2);
  const std::string table = CompareTable({*old, run});
  EXPECT_THAT(table, HasSubstr("| 3 drones, 2D |"));
  EXPECT_THAT(table, HasSubstr("| 5 drones, 3D |"));
}

// The later kinds' parameters are in the file; files written before them read the defaults.
TEST(ResultsIoTest, LaterCompromiseParametersRoundTripAndOldFilesReadDefaults) {
  EvaluationResults run = FakeShard(2, {});
  sim::CompromiseSpec& c = run.scenarios[1].spec.compromise;
  c.type = sim::CompromiseType::kMimic;
  c.process = sim::CompromiseProcess::kTakeover;
  c.drift_m_per_step = 0.05;
  c.ar1_rho = 0.8;
  c.ar1_position_m = 0.7;
  c.replay_delay = 7;
  c.spoof_velocity = 0.4;
  c.mimic_acceleration = 0.3;
  c.mimic_max_velocity = 0.9;
  c.dt = 0.05;
  c.takeover_first = 11;
  c.takeover_last = 22;
  c.takeover_senders = 2;
  const std::string json = ResultsToJson(run);
  auto back = ResultsFromJson(json, "run.json");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(ResultsToJson(*back), json);
  const sim::CompromiseSpec& b = back->scenarios[1].spec.compromise;
  EXPECT_EQ(b.type, sim::CompromiseType::kMimic);
  EXPECT_EQ(b.process, sim::CompromiseProcess::kTakeover);
  EXPECT_EQ(b.ar1_position_m, 0.7);
  EXPECT_EQ(b.takeover_senders, 2);
  EXPECT_FALSE(back->scenarios[0].spec.compromise.ar1_position_m.has_value());
  nlohmann::json old_file = nlohmann::json::parse(ResultsToJson(FakeShard(2, {})));
  for (auto& scenario : old_file.at("scenarios")) {
    for (const char* field :
         {"drift_m_per_step", "ar1_rho", "replay_delay", "spoof_velocity", "mimic_acceleration",
          "mimic_max_velocity", "dt", "takeover_first", "takeover_last", "takeover_senders"}) {
      ASSERT_EQ(scenario.erase(field), 1u) << field;
    }
  }
  auto old = ResultsFromJson(old_file.dump(), "old.json");
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ(old->scenarios[0].spec.compromise.replay_delay, sim::CompromiseSpec{}.replay_delay);
  EXPECT_EQ(ResultsToJson(*old), ResultsToJson(FakeShard(2, {})));
}

TEST(ResultsIoTest, MergeChecksThatShardsMakeOneWholeRun) {
  const EvaluationResults s0 = FakeShard(5, {0, 2}), s1 = FakeShard(5, {1, 2});
  auto merged = MergeShards({s1, s0});
  ASSERT_TRUE(merged.ok()) << merged.status();
  EXPECT_EQ(ResultsToJson(*merged), ResultsToJson(FakeShard(5, {})));
  EXPECT_THAT(std::string(MergeShards({s0}).status().message()), HasSubstr("shard 1/2 is missing"));
  EXPECT_THAT(std::string(MergeShards({s0, s0}).status().message()), HasSubstr("given twice"));
  EvaluationResults other = s1;
  other.command_line += " --episodes 2";
  EXPECT_THAT(std::string(MergeShards({s0, other}).status().message()),
              HasSubstr("different run"));
  EvaluationResults short_shard = s1;
  short_shard.scenarios.pop_back();
  EXPECT_THAT(std::string(MergeShards({s0, short_shard}).status().message()),
              HasSubstr("is in no shard"));
}

// A takeover gets its own columns in the targets table; runs without one keep theirs.
TEST(ReportTest, TakeoverGetsColumnsOnlyWhenARunHasIt) {
  EvaluationResults run = FakeShard(2, {});
  const std::string without = TargetsTable(run.scenarios);
  EXPECT_THAT(without, HasSubstr("| method | mean F1 independent | mean F1 bursts | lowest"));
  EXPECT_THAT(without, ::testing::Not(HasSubstr("takeover")));
  run.scenarios[1].spec.compromise.process = sim::CompromiseProcess::kTakeover;
  const std::string with = TargetsTable(run.scenarios);
  EXPECT_THAT(with, HasSubstr("| mean F1 bursts | mean F1 takeover | lowest type F1 |"));
  EXPECT_THAT(with, HasSubstr("| share of oracle, takeover | scenarios worse"));
  EXPECT_THAT(CompareTable({run}), HasSubstr("| improvement takeover % |"));
}

TEST(PlotsTest, BarsHangFromZeroAndEveryBarIsDrawn) {
  BarChart chart{"t & <title>", "y", {"a", "b"}, {{"up", {2.0, 3.0}}, {"down", {-1.0, NAN}}}};
  const std::string svg = RenderSvg(chart);
  EXPECT_THAT(svg, HasSubstr("<svg xmlns=\"http://www.w3.org/2000/svg\""));
  EXPECT_THAT(svg, HasSubstr("t &amp; &lt;title&gt;"));  // escaped
  EXPECT_THAT(svg, HasSubstr("<title>down, a: -1</title>"));
  EXPECT_THAT(svg, ::testing::Not(HasSubstr("down, b")));  // missing values draw nothing
  EXPECT_THAT(svg, HasSubstr(">-1</text>"));               // the axis covers the negative bar
  EXPECT_THAT(svg, HasSubstr("</svg>"));
}

// The acceptance check of sharding: running a tiny grid in two shards and merging gives the same
// report files, byte for byte, as running it whole.
TEST(ShardMergeTest, MergedShardsEqualTheUnshardedRun) {
  auto policy =
      sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) + "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  GridOptions o;
  o.types = "offset,noise";
  o.rates = "0.2";
  o.configurations = "comprehensive";
  o.recoveries = "historical_average,trend_extrapolation";
  auto grid = BuildGrid(o);
  ASSERT_TRUE(grid.ok());
  ASSERT_EQ(grid->size(), 4u);
  EvaluationOptions options;
  options.baseline_episodes = 6;
  options.episodes = 2;
  // Each run gets its own service, as parallel jobs would.
  auto run = [&](Shard shard) -> absl::StatusOr<EvaluationResults> {
    EmbeddedServer server;
    TrustClient client(server.address());
    Evaluator evaluator(sim::SwarmConfig{}, &*policy, &client, options);
    return RunGrid(evaluator, *grid, shard, "tif-client (test)");
  };
  const std::string dir = ::testing::TempDir() + "/shard_merge";
  std::filesystem::remove_all(dir);
  auto whole = run({});
  ASSERT_TRUE(whole.ok()) << whole.status();
  ASSERT_TRUE(WriteReport(dir + "/whole", *whole).ok());
  std::vector<EvaluationResults> shards;
  for (int i = 0; i < 2; ++i) {
    auto s = run({i, 2});
    ASSERT_TRUE(s.ok()) << s.status();
    ASSERT_EQ(s->scenarios.size(), 2u);
    ASSERT_TRUE(WriteReport(dir + "/shard" + std::to_string(i), *s).ok());
    // Read back from disk, as the merge step does.
    auto text = ReadFile(dir + "/shard" + std::to_string(i) + "/scenarios.json");
    ASSERT_TRUE(text.ok());
    auto parsed = ResultsFromJson(*text, "shard");
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    shards.push_back(*parsed);
  }
  auto merged = MergeShards(shards);
  ASSERT_TRUE(merged.ok()) << merged.status();
  // How the Kalman gate was tuned travels with the shards (the same baseline: the same levels).
  ASSERT_TRUE(merged->kalman_gate.has_value());
  EXPECT_EQ(merged->kalman_gate->options.acceleration_std,
            whole->kalman_gate->options.acceleration_std);
  ASSERT_TRUE(WriteReport(dir + "/merged", *merged).ok());
  for (const char* file : {"report.md", "scenarios.csv", "scenarios.json", "fig1_error_by_type.svg",
                           "fig2_improvement_by_type_and_rate.svg", "fig3_f1_by_configuration.svg"}) {
    auto a = ReadFile(dir + "/whole/" + file);
    auto b = ReadFile(dir + "/merged/" + file);
    ASSERT_TRUE(a.ok() && b.ok()) << file;
    EXPECT_EQ(*a, *b) << file;
  }
}

}  // namespace
}  // namespace tif::client
