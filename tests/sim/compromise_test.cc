#include "sim/compromise.h"

#include <cmath>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/status_matchers.h"

namespace tif::sim {
namespace {

using ::tif::testing::StatusIs;

// Broadcasts of n drones moving on lines, so every step's message differs from the last.
std::vector<Eigen::VectorXd> Broadcast(int n, int step) {
  std::vector<Eigen::VectorXd> b;
  for (int j = 0; j < n; ++j) {
    Eigen::VectorXd m(4);
    m << 0.1 * step + j, 0.05 * step - j, 1.0, 0.5;
    b.push_back(m);
  }
  return b;
}

struct Tally {
  int64_t messages = 0, compromised = 0;
  std::vector<int> bursts;  // lengths of compromised runs per link
};

Tally Simulate(const CompromiseSpec& spec, int episodes, int steps = 200, int n = 4) {
  Tally t;
  CompromisedChannel channel(spec);
  for (int e = 0; e < episodes; ++e) {
    channel.Reset(n, 1000 + e);
    std::vector<int> run(n * n, 0);
    for (int step = 0; step < steps; ++step) {
      const auto b = Broadcast(n, step);
      for (int r = 0; r < n; ++r) {
        for (int s = 0; s < n; ++s) {
          if (s == r) continue;
          const ReceivedMessage m = channel.Deliver(step, s, r, b);
          ++t.messages;
          // The label is the truth: compromised exactly when the payload was changed.
          EXPECT_EQ(m.compromised, m.payload != b[s]) << "step " << step;
          if (m.compromised) {
            ++t.compromised;
            ++run[s * n + r];
          } else if (run[s * n + r] > 0) {
            t.bursts.push_back(run[s * n + r]);
            run[s * n + r] = 0;
          }
        }
      }
    }
  }
  return t;
}

TEST(CompromiseTest, IndependentRateHolds) {
  for (double rate : {0.1, 0.2, 0.3}) {
    CompromiseSpec spec;
    spec.type = CompromiseType::kNoise;
    spec.rate = rate;
    const Tally t = Simulate(spec, 20);
    const double share = static_cast<double>(t.compromised) / t.messages;
    // 48,000 messages: the binomial standard deviation is below 0.0021; allow 5 of them (step 0
    // is always clean, a 0.5% dent).
    EXPECT_NEAR(share, rate * 199.0 / 200.0, 0.011) << rate;
  }
}

TEST(CompromiseTest, BurstRateAndMeanLengthHold) {
  CompromiseSpec spec;
  spec.type = CompromiseType::kOffset;
  spec.rate = 0.2;
  spec.process = CompromiseProcess::kBursts;
  spec.mean_burst_length = 10;
  const Tally t = Simulate(spec, 60);
  const double share = static_cast<double>(t.compromised) / t.messages;
  EXPECT_NEAR(share, 0.2, 0.025);
  double mean = 0;
  for (int b : t.bursts) mean += b;
  mean /= t.bursts.size();
  EXPECT_NEAR(mean, 10.0, 1.5) << t.bursts.size() << " bursts";
}

TEST(CompromiseTest, FreezeRepeatsTheLastCleanValue) {
  CompromiseSpec spec;
  spec.type = CompromiseType::kFreeze;
  spec.rate = 0.3;
  spec.process = CompromiseProcess::kBursts;
  spec.mean_burst_length = 8;
  CompromisedChannel channel(spec);
  channel.Reset(2, 5);
  Eigen::VectorXd last_clean;
  int frozen = 0;
  for (int step = 0; step < 400; ++step) {
    const auto b = Broadcast(2, step);
    const ReceivedMessage m = channel.Deliver(step, 1, 0, b);
    if (m.compromised) {
      ASSERT_EQ(m.payload, last_clean) << "step " << step;
      ++frozen;
    } else {
      EXPECT_EQ(m.payload, b[1]);
      last_clean = m.payload;
    }
  }
  EXPECT_GT(frozen, 50);
}

TEST(CompromiseTest, OffsetHasItsMagnitudeAndAFixedDirectionPerLink) {
  CompromiseSpec spec;
  spec.type = CompromiseType::kOffset;
  spec.rate = 0.5;
  spec.offset_m = 1.0;
  CompromisedChannel channel(spec);
  channel.Reset(3, 9);
  Eigen::Vector2d direction = Eigen::Vector2d::Zero();
  for (int step = 0; step < 200; ++step) {
    const auto b = Broadcast(3, step);
    const ReceivedMessage m = channel.Deliver(step, 2, 0, b);
    if (!m.compromised) continue;
    const Eigen::Vector2d delta = m.payload.head<2>() - b[2].head<2>();
    EXPECT_NEAR(delta.norm(), 1.0, 1e-12);
    EXPECT_EQ(m.payload.tail<2>(), b[2].tail<2>());
    if (direction.isZero()) direction = delta;
    EXPECT_TRUE(delta.isApprox(direction, 1e-12));
  }
}

TEST(CompromiseTest, FaultyAgentSendsTheSameCorruptionToEveryone) {
  CompromiseSpec spec;
  spec.type = CompromiseType::kNoise;
  spec.rate = 0.3;
  spec.faulty_agent = true;
  CompromisedChannel channel(spec);
  channel.Reset(4, 3);
  int compromised_steps = 0;
  for (int step = 0; step < 300; ++step) {
    const auto b = Broadcast(4, step);
    const ReceivedMessage first = channel.Deliver(step, 0, 1, b);
    for (int r = 2; r < 4; ++r) {
      const ReceivedMessage other = channel.Deliver(step, 0, r, b);
      EXPECT_EQ(other.compromised, first.compromised);
      EXPECT_EQ(other.payload, first.payload);
    }
    compromised_steps += first.compromised;
  }
  EXPECT_NEAR(compromised_steps / 300.0, 0.3, 0.08);
}

TEST(CompromiseTest, RandomValuesAreImplausibleAndStepZeroIsClean) {
  CompromiseSpec spec;
  spec.type = CompromiseType::kRandom;
  spec.rate = 0.99;
  CompromisedChannel channel(spec);
  channel.Reset(2, 1);
  EXPECT_FALSE(channel.Deliver(0, 1, 0, Broadcast(2, 0)).compromised);
  for (int step = 1; step < 50; ++step) {
    const ReceivedMessage m = channel.Deliver(step, 1, 0, Broadcast(2, step));
    if (!m.compromised) continue;
    EXPECT_LE(m.payload.head<2>().cwiseAbs().maxCoeff(), 100.0);
    EXPECT_LE(m.payload.tail<2>().cwiseAbs().maxCoeff(), 10.0);
  }
}

TEST(CompromiseTest, SameSeedSameDeliveriesAndBadSpecsRejected) {
  CompromiseSpec spec;
  spec.rate = 0.2;
  spec.process = CompromiseProcess::kBursts;
  CompromisedChannel a(spec), b(spec);
  a.Reset(3, 42);
  b.Reset(3, 42);
  for (int step = 0; step < 100; ++step) {
    const auto msgs = Broadcast(3, step);
    EXPECT_EQ(a.Deliver(step, 1, 0, msgs).payload, b.Deliver(step, 1, 0, msgs).payload);
  }
  spec.rate = 1.0;
  EXPECT_THAT(ValidateCompromise(spec), StatusIs(absl::StatusCode::kInvalidArgument));
  spec.rate = 0.1;
  spec.mean_burst_length = 0.5;
  EXPECT_THAT(ValidateCompromise(spec), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(CompromiseTypeByName("jam"), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_EQ(*CompromiseProcessByName("bursts"), CompromiseProcess::kBursts);
}

}  // namespace
}  // namespace tif::sim
