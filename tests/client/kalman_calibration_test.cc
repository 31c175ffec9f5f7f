// The Kalman arm's gate tuned on the clean baseline (client/baseline_filters.h): the chosen
// process noise is the smallest within the false-alarm budget, and the budget holds on clean
// flights the gate was not tuned on, flown with the gate in the loop.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "client/baseline_filters.h"
#include "client/results_io.h"
#include "gtest/gtest.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "sim/swarm_env.h"

namespace tif::client {
namespace {

constexpr int kFlights = 30;

class KalmanCalibrationTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto policy =
        sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) + "/models/policy_3drones.tifp");
    ASSERT_TRUE(policy.ok()) << policy.status();
    policy_ = new sim::MappoPolicy(*std::move(policy));
    auto baseline = sim::RecordBaseline(sim::SwarmConfig{}, *policy_, {}, kFlights, 200000);
    ASSERT_TRUE(baseline.ok()) << baseline.status();
    baseline_ = new sim::SwarmBaseline(*std::move(baseline));
    auto tuned = CalibrateKalman(*baseline_, KalmanCalibrationOptions{});
    ASSERT_TRUE(tuned.ok()) << tuned.status();
    tuned_ = new KalmanCalibration(*std::move(tuned));
  }
  static void TearDownTestSuite() {
    delete tuned_;
    delete baseline_;
    delete policy_;
  }

  // Clean flights of seeds first_seed.. flown with `gate` in the loop: the share of the
  // messages it flagged.
  static double ClosedLoopRejections(const KalmanFilter::Options& gate, uint64_t first_seed,
                                     int flights) {
    const sim::SwarmConfig config;
    auto env = sim::SwarmEnv::Create(config, nullptr);
    EXPECT_TRUE(env.ok());
    class Counting final : public sim::InboxFilter {
     public:
      explicit Counting(KalmanFilter* inner) : inner_(inner) {}
      absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override {
        if (auto s = inner_->Filter(step, inboxes); !s.ok()) return s;
        for (size_t i = 0; i < inboxes.size(); ++i) {
          for (size_t j = 0; j < inboxes[i].messages.size(); ++j) {
            if (j == i) continue;
            flagged += inboxes[i].messages[j].flagged ? 1 : 0;
            ++messages;
          }
        }
        return absl::OkStatus();
      }
      KalmanFilter* inner_;
      int64_t flagged = 0, messages = 0;
    };
    KalmanFilter filter(gate);
    Counting counting(&filter);
    (*env)->set_inbox_filter(&counting);
    std::vector<Eigen::VectorXd> actions(config.num_agents);
    for (int e = 0; e < flights; ++e) {
      filter.Reset();
      auto obs = (*env)->Reset(first_seed + e);
      EXPECT_TRUE(obs.ok());
      for (int t = 0; t < config.max_steps; ++t) {
        for (int i = 0; i < config.num_agents; ++i) actions[i] = policy_->Act(i, (*obs)[i]);
        auto step = (*env)->Step(actions);
        EXPECT_TRUE(step.ok());
        *obs = std::move(step->observations);
      }
    }
    return static_cast<double>(counting.flagged) / counting.messages;
  }

  static KalmanFilter::Options WithAcceleration(double level) {
    KalmanFilter::Options o = tuned_->options;
    o.acceleration_std = level;
    return o;
  }

  static sim::MappoPolicy* policy_;
  static sim::SwarmBaseline* baseline_;
  static KalmanCalibration* tuned_;
};

sim::MappoPolicy* KalmanCalibrationTest::policy_ = nullptr;
sim::SwarmBaseline* KalmanCalibrationTest::baseline_ = nullptr;
KalmanCalibration* KalmanCalibrationTest::tuned_ = nullptr;

TEST_F(KalmanCalibrationTest, ChoosesTheSmallestProcessNoiseWithinTheBudget) {
  const KalmanCalibration& k = *tuned_;
  ASSERT_TRUE(k.calibrated);
  ASSERT_TRUE(k.within_budget);
  EXPECT_EQ(k.budget, 0.01);
  EXPECT_EQ(k.flights, kFlights);
  EXPECT_EQ(k.messages, int64_t{kFlights} * 200 * 3 * 2);
  // Its reported rate is what the gate does on the baseline, and it is within the budget.
  auto at_chosen = KalmanRejectionRate(*baseline_, k.options, kFlights);
  ASSERT_TRUE(at_chosen.ok());
  EXPECT_DOUBLE_EQ(*at_chosen, k.rejection_rate);
  EXPECT_LE(*at_chosen, 0.01);
  // Just below it the gate rejects more than the budget: the bracket has closed to the
  // bisection's resolution (2^(1/64)).
  ASSERT_GT(k.below_acceleration_std, 0);
  EXPECT_LE(k.options.acceleration_std / k.below_acceleration_std, std::pow(2.0, 1.0 / 64) + 1e-9);
  auto at_below =
      KalmanRejectionRate(*baseline_, WithAcceleration(k.below_acceleration_std), kFlights);
  ASSERT_TRUE(at_below.ok());
  EXPECT_GT(*at_below, 0.01);
  EXPECT_DOUBLE_EQ(*at_below, k.below_rejection_rate);
  // Every smaller level, tried or not, fails the budget.
  for (const auto& l : k.sweep) {
    if (l.continuous_process_noise == k.options.continuous_process_noise &&
        l.acceleration_std < k.options.acceleration_std) {
      EXPECT_GT(l.rejection_rate, 0.01) << l.acceleration_std;
    }
  }
  // The discrete model (the fixed gate's) is kept when one of its levels passes.
  if (k.options.continuous_process_noise) {
    for (const auto& l : k.sweep) {
      if (!l.continuous_process_noise) EXPECT_GT(l.rejection_rate, 0.01) << l.acceleration_std;
    }
  }
  for (double factor : {0.9, 0.7, 0.5, 0.25}) {
    auto rate = KalmanRejectionRate(
        *baseline_, WithAcceleration(factor * k.options.acceleration_std), kFlights);
    ASSERT_TRUE(rate.ok());
    EXPECT_GT(*rate, 0.01) << factor;
  }
  // The measurement noise comes from the baseline, not from the fixed levels.
  EXPECT_NE(k.options.position_std, KalmanFilter::Options{}.position_std);
  EXPECT_NE(k.options.velocity_std, KalmanFilter::Options{}.velocity_std);
  EXPECT_GE(k.options.position_std, 1e-3);
  EXPECT_GE(k.options.velocity_std, 1e-3);
}

// The false-alarm share on clean flights the gate was not tuned on, in closed loop: within the
// budget give or take sampling (1% +- 0.6 pt on 7,200 messages), where the fixed levels the gate
// had before flag several times the budget.
TEST_F(KalmanCalibrationTest, HeldOutCleanFlightsStayNearTheBudget) {
  const double tuned = ClosedLoopRejections(tuned_->options, 900000, 6);
  EXPECT_NEAR(tuned, 0.01, 0.006);
  const double fixed = ClosedLoopRejections(KalmanFilter::Options{}, 900000, 6);
  EXPECT_GT(fixed, 0.03);
  RecordProperty("tuned_rejections", std::to_string(tuned));
  RecordProperty("fixed_rejections", std::to_string(fixed));
}

// The same baseline gives the same levels, bit for bit.
TEST_F(KalmanCalibrationTest, IsDeterministic) {
  auto again = CalibrateKalman(*baseline_, KalmanCalibrationOptions{});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->options.acceleration_std, tuned_->options.acceleration_std);
  EXPECT_EQ(again->options.position_std, tuned_->options.position_std);
  EXPECT_EQ(again->options.velocity_std, tuned_->options.velocity_std);
  EXPECT_EQ(again->sweep, tuned_->sweep);
}

TEST_F(KalmanCalibrationTest, RefusesBadBudgetsAndBaselines) {
  KalmanCalibrationOptions bad;
  bad.budget = 0;
  EXPECT_EQ(CalibrateKalman(*baseline_, bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad.budget = 0.01;
  bad.grid_factor = 1;
  EXPECT_EQ(CalibrateKalman(*baseline_, bad).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CalibrateKalman(sim::SwarmBaseline{}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  sim::SwarmBaseline odd = *baseline_;
  odd[1][0][5].messages[0].resize(5);
  EXPECT_EQ(CalibrateKalman(odd, {}).status().code(), absl::StatusCode::kInvalidArgument);
}

// The results file keeps how the gate was set; files without it still read.
TEST_F(KalmanCalibrationTest, ResultsFileKeepsTheLevels) {
  EvaluationResults run;
  run.command_line = "tif-client";
  run.kalman_gate = *tuned_;
  auto back = ResultsFromJson(ResultsToJson(run), "test");
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(back->kalman_gate.has_value());
  EXPECT_EQ(back->kalman_gate->options.acceleration_std, tuned_->options.acceleration_std);
  EXPECT_EQ(back->kalman_gate->options.position_std, tuned_->options.position_std);
  EXPECT_EQ(back->kalman_gate->below_acceleration_std, tuned_->below_acceleration_std);
  EXPECT_EQ(back->kalman_gate->sweep, tuned_->sweep);
  EXPECT_EQ(back->kalman_gate->messages, tuned_->messages);
  run.kalman_gate.reset();
  auto old = ResultsFromJson(ResultsToJson(run), "test");
  ASSERT_TRUE(old.ok());
  EXPECT_FALSE(old->kalman_gate.has_value());
}

}  // namespace
}  // namespace tif::client
