#include "sim/compromise.h"

#include <cmath>
#include <cstring>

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

// Broadcasts of n drones in `dims` dimensions whose velocities change every step and whose
// positions integrate them: p_t = p_{t-1} + v_t dt with dt = 0.1, in closed form (polynomials
// only, so the messages are the same bits wherever the test runs).
std::vector<Eigen::VectorXd> Moving(int n, int step, int dims) {
  std::vector<Eigen::VectorXd> b;
  const double t = step;
  for (int j = 0; j < n; ++j) {
    Eigen::VectorXd m(2 * dims);
    for (int c = 0; c < dims; ++c) {
      const double base = 1.0 - 0.3 * j - 0.2 * c;
      const double ramp = 0.01 * (c + 1);
      m(dims + c) = base + ramp * t;
      m(c) = 2.0 * j - c + 0.1 * (base * t + ramp * t * (t + 1) / 2);
    }
    b.push_back(m);
  }
  return b;
}

// FNV-1a over the bits of every delivered value and label.
class Checksum {
 public:
  void Add(const ReceivedMessage& m) {
    for (Eigen::Index k = 0; k < m.payload.size(); ++k) {
      uint64_t bits;
      const double v = m.payload(k);
      std::memcpy(&bits, &v, sizeof bits);
      Mix(bits);
    }
    Mix(m.compromised ? 1 : 0);
  }
  uint64_t value() const { return hash_; }

 private:
  void Mix(uint64_t word) {
    for (int byte = 0; byte < 8; ++byte) {
      hash_ ^= (word >> (8 * byte)) & 0xff;
      hash_ *= 0x100000001b3ULL;
    }
  }
  uint64_t hash_ = 0xcbf29ce484222325ULL;
};

// Every delivery of three episodes of a 4-drone swarm, receivers then senders in the
// environment's order.
uint64_t DeliveryChecksum(const CompromiseSpec& spec, int dims) {
  CompromisedChannel channel(spec);
  Checksum sum;
  for (int e = 0; e < 3; ++e) {
    channel.Reset(4, 77 + e);
    for (int step = 0; step < 150; ++step) {
      const auto b = Moving(4, step, dims);
      for (int r = 0; r < 4; ++r) {
        for (int s = 0; s < 4; ++s) {
          if (s != r) sum.Add(channel.Deliver(step, s, r, b));
        }
      }
    }
  }
  return sum.value();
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

// The kinds and processes that existed before drift, ar1, gauss_all, replay, spoof, mimic and
// takeover give the same deliveries, bit for bit, as the code they were recorded on (commit
// 85fb60c): adding kinds must not move a single draw of the old ones. The values hold for this
// toolchain's standard library (its distributions and libm).
TEST(CompromiseTest, OldKindsAndProcessesKeepTheirDeliveries) {
  struct Case {
    CompromiseType type;
    CompromiseProcess process;
    bool faulty_agent;
    int dims;
    uint64_t checksum;
  };
  const std::vector<Case> cases = {
      {CompromiseType::kFreeze, CompromiseProcess::kIndependent, false, 2, 0xc6c5b25d2eb0ed2bULL},
      {CompromiseType::kFreeze, CompromiseProcess::kIndependent, false, 3, 0xd435dc25ebd289f3ULL},
      {CompromiseType::kFreeze, CompromiseProcess::kIndependent, true, 2, 0xf8811a2b97174ba9ULL},
      {CompromiseType::kFreeze, CompromiseProcess::kIndependent, true, 3, 0xa4d2cd32b16d8cb3ULL},
      {CompromiseType::kFreeze, CompromiseProcess::kBursts, false, 2, 0x94ebc105452a81e6ULL},
      {CompromiseType::kFreeze, CompromiseProcess::kBursts, false, 3, 0xf3bbff873d75f97dULL},
      {CompromiseType::kFreeze, CompromiseProcess::kBursts, true, 2, 0xed5d3423cf91ba9dULL},
      {CompromiseType::kFreeze, CompromiseProcess::kBursts, true, 3, 0xcd6150e7a2964c9dULL},
      {CompromiseType::kOffset, CompromiseProcess::kIndependent, false, 2, 0x21907f2ec2d1d11eULL},
      {CompromiseType::kOffset, CompromiseProcess::kIndependent, false, 3, 0x18daaf945369c7a4ULL},
      {CompromiseType::kOffset, CompromiseProcess::kIndependent, true, 2, 0x8832fe5b3c3b088dULL},
      {CompromiseType::kOffset, CompromiseProcess::kIndependent, true, 3, 0xb02810be41e40fc0ULL},
      {CompromiseType::kOffset, CompromiseProcess::kBursts, false, 2, 0xd9069c9155e64d3ULL},
      {CompromiseType::kOffset, CompromiseProcess::kBursts, false, 3, 0x54c1f469aa5ebe3cULL},
      {CompromiseType::kOffset, CompromiseProcess::kBursts, true, 2, 0xc3494c26958286b8ULL},
      {CompromiseType::kOffset, CompromiseProcess::kBursts, true, 3, 0xf495b56cad27d00cULL},
      {CompromiseType::kNoise, CompromiseProcess::kIndependent, false, 2, 0x8004b9ecd33ad203ULL},
      {CompromiseType::kNoise, CompromiseProcess::kIndependent, false, 3, 0x877981b75cb3cadbULL},
      {CompromiseType::kNoise, CompromiseProcess::kIndependent, true, 2, 0x555904de704667bfULL},
      {CompromiseType::kNoise, CompromiseProcess::kIndependent, true, 3, 0x6e874284dcdf9914ULL},
      {CompromiseType::kNoise, CompromiseProcess::kBursts, false, 2, 0xf2bdb06966fe6900ULL},
      {CompromiseType::kNoise, CompromiseProcess::kBursts, false, 3, 0x34ae5429f4ecfa88ULL},
      {CompromiseType::kNoise, CompromiseProcess::kBursts, true, 2, 0x4131415e5ed0e464ULL},
      {CompromiseType::kNoise, CompromiseProcess::kBursts, true, 3, 0xc3556a610b97291bULL},
      {CompromiseType::kRandom, CompromiseProcess::kIndependent, false, 2, 0xa04e5ad590766257ULL},
      {CompromiseType::kRandom, CompromiseProcess::kIndependent, false, 3, 0xa419ef17a56c63aaULL},
      {CompromiseType::kRandom, CompromiseProcess::kIndependent, true, 2, 0xec58e2769b48ebd3ULL},
      {CompromiseType::kRandom, CompromiseProcess::kIndependent, true, 3, 0xe6f4edd29361dff2ULL},
      {CompromiseType::kRandom, CompromiseProcess::kBursts, false, 2, 0x122083b0c57602ULL},
      {CompromiseType::kRandom, CompromiseProcess::kBursts, false, 3, 0x9240756f5e6bc376ULL},
      {CompromiseType::kRandom, CompromiseProcess::kBursts, true, 2, 0x94670e9a8ad29c7ULL},
      {CompromiseType::kRandom, CompromiseProcess::kBursts, true, 3, 0x7a6d2b891f63075cULL},
  };
  for (const Case& c : cases) {
    CompromiseSpec spec;
    spec.type = c.type;
    spec.process = c.process;
    spec.faulty_agent = c.faulty_agent;
    spec.rate = 0.2;
    const uint64_t got = DeliveryChecksum(spec, c.dims);
    EXPECT_EQ(got, c.checksum) << CompromiseTypeName(c.type) << " "
                               << CompromiseProcessName(c.process)
                               << (c.faulty_agent ? " faulty" : "") << " " << c.dims << "D: 0x"
                               << std::hex << got;
  }
}

}  // namespace
}  // namespace tif::sim
