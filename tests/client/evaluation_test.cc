#include "client/evaluation.h"

#include "client/baseline_filters.h"
#include "client/detection_metrics.h"
#include "client/metrics_export.h"
#include "common/file_io.h"
#include "server/embedded_server.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace tif::client {
namespace {

using server::EmbeddedServer;

// An inbox of receiver `receiver` whose other messages have the given (compromised, flagged).
sim::Inbox MakeInbox(int receiver, const std::vector<std::pair<bool, bool>>& truth_and_flag) {
  sim::Inbox inbox;
  inbox.messages.resize(truth_and_flag.size() + 1);
  size_t k = 0;
  for (int s = 0; s < static_cast<int>(inbox.messages.size()); ++s) {
    inbox.messages[s].payload = Eigen::Vector4d::Zero();
    if (s == receiver) continue;
    inbox.messages[s].compromised = truth_and_flag[k].first;
    inbox.messages[s].flagged = truth_and_flag[k].second;
    ++k;
  }
  return inbox;
}

TEST(DetectionMetricsTest, CountsAndScoresOnHandMadeLabels) {
  DetectionTally tally;
  // (compromised, flagged) for senders 1 and 2 of receiver 0, over four steps.
  tally.Observe(0, MakeInbox(0, {{true, true}, {false, false}}));    // TP, TN
  tally.Observe(0, MakeInbox(0, {{true, false}, {false, true}}));    // FN, FP
  tally.Observe(0, MakeInbox(0, {{false, false}, {false, true}}));   // TN, FP (run of 2)
  tally.Observe(0, MakeInbox(0, {{false, false}, {false, false}}));  // TN, TN
  const DetectionCounts c = tally.Finish();
  EXPECT_EQ(c.true_positives, 1);
  EXPECT_EQ(c.false_negatives, 1);
  EXPECT_EQ(c.false_positives, 2);
  EXPECT_EQ(c.true_negatives, 4);
  EXPECT_DOUBLE_EQ(c.precision(), 1.0 / 3);
  EXPECT_DOUBLE_EQ(c.recall(), 0.5);
  EXPECT_DOUBLE_EQ(c.f1(), 2 * (1.0 / 3) * 0.5 / (1.0 / 3 + 0.5));
  EXPECT_DOUBLE_EQ(c.accuracy(), 5.0 / 8);
  EXPECT_DOUBLE_EQ(c.false_positive_rate(), 2.0 / 6);
  EXPECT_EQ(c.longest_false_alarm_run, 2);
  EXPECT_EQ(c.false_alarm_runs, 1);
  DetectionCounts none;
  EXPECT_EQ(none.precision(), 1.0);
  EXPECT_EQ(none.recall(), 1.0);
}

// 60 steps of smooth constant-velocity messages between two drones, with a 3 m jump in one
// component of sender 1's message at step 40. Returns what receiver 0 got at step 40 and counts
// the flags.
struct JumpRun {
  int flagged_clean = 0;
  bool flagged_jump = false;
  Eigen::VectorXd at_jump;
};
JumpRun RunJump(KalmanFilter& kalman, const Eigen::VectorXd& start, const Eigen::VectorXd& rate,
                int jump_component) {
  JumpRun run;
  for (int step = 0; step < 60; ++step) {
    std::vector<sim::Inbox> inboxes(2);
    for (int i = 0; i < 2; ++i) {
      inboxes[i].messages.resize(2);
      for (int j = 0; j < 2; ++j) {
        Eigen::VectorXd m = start + step * rate;
        if (j == 1 && step == 40) m(jump_component) += 3.0;
        inboxes[i].messages[j].payload = m;
      }
    }
    EXPECT_TRUE(kalman.Filter(step, inboxes).ok());
    const bool flagged = inboxes[0].messages[1].flagged;
    if (step == 40) {
      run.flagged_jump = flagged;
      run.at_jump = inboxes[0].messages[1].payload;
    } else {
      run.flagged_clean += flagged;
    }
  }
  return run;
}

TEST(BaselineFiltersTest, KalmanGatesAJumpAndPassesSmoothMotion) {
  KalmanFilter kalman;
  const JumpRun run = RunJump(kalman, (Eigen::VectorXd(4) << 0, 0, 1.0, 0.5).finished(),
                              (Eigen::VectorXd(4) << 0.1, 0.05, 0, 0).finished(), 0);
  EXPECT_TRUE(run.flagged_jump);
  EXPECT_EQ(run.flagged_clean, 0);
  EXPECT_NEAR(run.at_jump(0), 4.0, 0.2);  // replaced by the prediction
}

// In 3D the gate works on [x, y, z, vx, vy, vz]: a jump in altitude alone is gated, and the
// prediction replaces all six values.
TEST(BaselineFiltersTest, KalmanGatesAVerticalJumpInSpace) {
  KalmanFilter kalman;
  const JumpRun run =
      RunJump(kalman, (Eigen::VectorXd(6) << 0, 0, 20, 1.0, 0.5, 0.2).finished(),
              (Eigen::VectorXd(6) << 0.1, 0.05, 0.02, 0, 0, 0).finished(), 2);
  EXPECT_TRUE(run.flagged_jump);
  EXPECT_EQ(run.flagged_clean, 0);
  EXPECT_NEAR(run.at_jump(2), 20.8, 0.2);  // replaced by the prediction
  EXPECT_NEAR(run.at_jump(5), 0.2, 0.05);
  std::vector<sim::Inbox> odd(2);
  for (auto& inbox : odd) inbox.messages.assign(2, sim::ReceivedMessage{Eigen::VectorXd::Zero(5)});
  EXPECT_EQ(kalman.Filter(61, odd).code(), absl::StatusCode::kInvalidArgument);
}

// A tiny grid end to end through the embedded service.
TEST(EvaluatorTest, TinyGridRunsEveryArmOnPairedSeeds) {
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  EmbeddedServer server;
  TrustClient client(server.address());
  EvaluationOptions options;
  options.baseline_episodes = 12;
  options.episodes = 2;
  Evaluator evaluator(sim::SwarmConfig{}, &*policy, &client, options);
  ScenarioSpec spec;
  spec.compromise.type = sim::CompromiseType::kOffset;
  spec.compromise.rate = 0.2;
  spec.compromise.offset_m = 4.0;
  auto result = evaluator.Run(spec);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->arms.size(), ArmNames().size());
  for (size_t i = 0; i < ArmNames().size(); ++i) EXPECT_EQ(result->arms[i].arm, ArmNames()[i]);
  const ArmResult* oracle = result->Arm("oracle");
  EXPECT_EQ(oracle->detection.f1(), 1.0);  // ground truth
  EXPECT_GT(oracle->detection.true_positives, 0);
  EXPECT_FALSE(result->Arm("clean")->has_detection);
  EXPECT_EQ(result->Arm("tif_clean")->detection.true_positives, 0);  // nothing to find
  // Offsets of 4 m hurt the unfiltered swarm, and the oracle recovers most of it.
  EXPECT_GT(result->Arm("no_filter")->mean_formation_error,
            result->Arm("clean")->mean_formation_error);
  EXPECT_GT(result->ImprovementPercent("oracle"), 0.0);
  // The Kalman arm's gate was tuned on the baseline (its 12 flights) within the 1% budget; on
  // a clean channel (2,400 messages) it flags about that share, where the fixed levels flag
  // 5-14% of genuine messages.
  ASSERT_TRUE(evaluator.kalman_calibration().has_value());
  EXPECT_TRUE(evaluator.kalman_calibration()->calibrated);
  EXPECT_EQ(evaluator.kalman_calibration()->flights, 12);
  EXPECT_LE(evaluator.kalman_calibration()->rejection_rate, 0.01);
  const ArmResult* kalman_clean = result->Arm("kalman_clean");
  EXPECT_EQ(kalman_clean->detection.true_positives + kalman_clean->detection.false_negatives, 0);
  EXPECT_LT(kalman_clean->detection.false_positive_rate(), 0.025);
  // Exported per scenario; the exposition is valid for promtool.
  auto exporter = EvaluationExporter::Create("127.0.0.1:0", "");
  ASSERT_TRUE(exporter.ok()) << exporter.status();
  ASSERT_TRUE((*exporter)->Publish(*result).ok());
  // A second scenario: its values join the same families (HELP and TYPE once each).
  ScenarioResult other = *result;
  other.spec.compromise.rate = 0.3;
  ASSERT_TRUE((*exporter)->Publish(other).ok());
  const std::string text = (*exporter)->Exposition();
  EXPECT_THAT(text, ::testing::HasSubstr("tif_eval_formation_error_meters{arm=\"tif\""));
  EXPECT_THAT(text, ::testing::HasSubstr("rate=\"0.30\""));
  EXPECT_THAT(text, ::testing::HasSubstr("tif_eval_scenarios_completed_total 2"));
  const std::string path = ::testing::TempDir() + "/tif_eval_metrics.txt";
  ASSERT_TRUE(WriteFileAtomically(path, text).ok());
  EXPECT_EQ(std::system(("/usr/bin/promtool check metrics < " + path).c_str()), 0);
  // Paired seeds: running the same scenario again gives the same numbers.
  auto again = evaluator.Run(spec);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->Arm("tif")->episode_errors, result->Arm("tif")->episode_errors);
}

// A takeover of a minority runs through every arm; one of half the swarm or more is refused
// before anything is fitted.
TEST(EvaluatorTest, TakeoverRunsForAMinorityAndIsRefusedForHalfTheSwarm) {
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  EmbeddedServer server;
  TrustClient client(server.address());
  EvaluationOptions options;
  options.baseline_episodes = 6;
  options.calibration_episodes = 2;
  options.episodes = 1;
  Evaluator evaluator(sim::SwarmConfig{}, &*policy, &client, options);
  ScenarioSpec spec;
  spec.compromise.type = sim::CompromiseType::kSpoof;
  spec.compromise.process = sim::CompromiseProcess::kTakeover;
  spec.compromise.rate = 0;
  spec.compromise.takeover_senders = 2;
  auto refused = evaluator.Run(spec);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.status().message()), ::testing::HasSubstr("takeover_senders"));
  spec.compromise.takeover_senders = 1;
  auto result = evaluator.Run(spec);
  ASSERT_TRUE(result.ok()) << result.status();
  const ArmResult* oracle = result->Arm("oracle");
  EXPECT_EQ(oracle->detection.f1(), 1.0);
  // One sender lies to two receivers from a step in [30, 120) to the last of the episode.
  EXPECT_GE(oracle->detection.true_positives, 2 * (sim::SwarmConfig{}.max_steps - 120));
  EXPECT_LE(oracle->detection.true_positives, 2 * (sim::SwarmConfig{}.max_steps - 30));
}

}  // namespace
}  // namespace tif::client
