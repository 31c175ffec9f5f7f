#include "sim/compromise.h"

#include <cmath>
#include <cstring>
#include <functional>
#include <optional>
#include <set>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/status_matchers.h"

namespace tif::sim {
namespace {

using ::testing::HasSubstr;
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

// One episode through the channel: what each sender broadcast and what each receiver got.
struct Flight {
  std::vector<std::vector<Eigen::VectorXd>> sent;              // [step][sender]
  std::vector<std::vector<std::vector<ReceivedMessage>>> got;  // [step][receiver][sender]
};

Flight Fly(CompromisedChannel& channel, int n, int dims, int steps, uint64_t seed) {
  Flight f;
  channel.Reset(n, seed);
  for (int step = 0; step < steps; ++step) {
    f.sent.push_back(Moving(n, step, dims));
    f.got.emplace_back(n, std::vector<ReceivedMessage>(n));
    for (int r = 0; r < n; ++r) {
      for (int s = 0; s < n; ++s) {
        if (s != r) f.got[step][r][s] = channel.Deliver(step, s, r, f.sent[step]);
      }
    }
  }
  return f;
}

// The k of every message of a link: its place in the current compromise run (0: clean).
std::vector<int> RunSteps(const Flight& f, int receiver, int sender) {
  std::vector<int> k(f.got.size(), 0);
  for (size_t t = 1; t < f.got.size(); ++t) {
    if (f.got[t][receiver][sender].compromised) k[t] = k[t - 1] + 1;
  }
  return k;
}

constexpr CompromiseType kNewTypes[] = {CompromiseType::kDrift,    CompromiseType::kAr1,
                                        CompromiseType::kGaussAll, CompromiseType::kReplay,
                                        CompromiseType::kSpoof,    CompromiseType::kMimic};
constexpr CompromiseProcess kAllProcesses[] = {
    CompromiseProcess::kIndependent, CompromiseProcess::kBursts, CompromiseProcess::kTakeover};

TEST(CompromiseTest, NewKindsAreLabelledCompromisedExactlyWhenManipulated) {
  for (CompromiseType type : kNewTypes) {
    for (CompromiseProcess process : kAllProcesses) {
      for (int dims : {2, 3}) {
        CompromiseSpec spec;
        spec.type = type;
        spec.process = process;
        spec.rate = 0.3;
        CompromisedChannel channel(spec);
        int64_t compromised = 0;
        for (int e = 0; e < 3; ++e) {
          const Flight f = Fly(channel, 5, dims, 200, 10 + e);
          for (size_t t = 0; t < f.got.size(); ++t) {
            for (int r = 0; r < 5; ++r) {
              for (int s = 0; s < 5; ++s) {
                if (s == r) continue;
                const ReceivedMessage& m = f.got[t][r][s];
                ASSERT_EQ(m.payload.size(), 2 * dims);
                ASSERT_EQ(m.compromised, m.payload != f.sent[t][s])
                    << CompromiseTypeName(type) << " " << CompromiseProcessName(process) << " "
                    << dims << "D step " << t;
                compromised += m.compromised;
              }
            }
          }
        }
        EXPECT_GT(compromised, 100)
            << CompromiseTypeName(type) << " " << CompromiseProcessName(process);
      }
    }
  }
}

TEST(CompromiseTest, DriftGrowsLinearlyInAFixedDirectionPerLink) {
  for (int dims : {2, 3}) {
    CompromiseSpec spec;
    spec.type = CompromiseType::kDrift;
    spec.process = CompromiseProcess::kBursts;
    spec.rate = 0.3;
    spec.mean_burst_length = 15;
    CompromisedChannel channel(spec);
    const Flight f = Fly(channel, 3, dims, 300, 4);
    int longest = 0;
    for (int r = 0; r < 3; ++r) {
      for (int s = 0; s < 3; ++s) {
        if (s == r) continue;
        const std::vector<int> k = RunSteps(f, r, s);
        Eigen::VectorXd direction;
        for (size_t t = 0; t < k.size(); ++t) {
          if (k[t] == 0) continue;
          const Eigen::VectorXd& m = f.got[t][r][s].payload;
          const Eigen::VectorXd delta = m.head(dims) - f.sent[t][s].head(dims);
          EXPECT_NEAR(delta.norm(), 0.03 * k[t], 1e-9) << dims << "D k " << k[t];
          EXPECT_EQ(m.tail(dims), f.sent[t][s].tail(dims));  // velocity unchanged
          if (direction.size() == 0) direction = delta.normalized();
          EXPECT_TRUE(delta.normalized().isApprox(direction, 1e-9));
          longest = std::max(longest, k[t]);
        }
      }
    }
    EXPECT_GT(longest, 20);
  }
}

// Takeover from step 1 for long compromise runs: the noise keeps its stationary sd and its
// lag-1 correlation is rho.
TEST(CompromiseTest, Ar1NoiseHasItsStationarySdAndCorrelation) {
  for (int dims : {2, 3}) {
    for (std::optional<double> sd : {std::optional<double>(), std::optional<double>(0.5)}) {
      CompromiseSpec spec;
      spec.type = CompromiseType::kAr1;
      spec.process = CompromiseProcess::kTakeover;
      spec.takeover_first = 1;
      spec.takeover_last = 2;
      spec.ar1_position_m = sd;
      CompromisedChannel channel(spec);
      double sum_sq = 0, sum_lag = 0;
      int64_t count = 0;
      for (int e = 0; e < 40; ++e) {
        const Flight f = Fly(channel, 3, dims, 200, 100 + e);
        for (int r = 0; r < 3; ++r) {
          for (int s = 0; s < 3; ++s) {
            if (s == r || !f.got[1][r][s].compromised) continue;
            for (size_t t = 2; t < f.got.size(); ++t) {
              const Eigen::VectorXd e_now = f.got[t][r][s].payload - f.sent[t][s];
              const Eigen::VectorXd e_before = f.got[t - 1][r][s].payload - f.sent[t - 1][s];
              EXPECT_EQ(e_now.tail(dims).norm(), 0.0);  // velocity unchanged
              sum_sq += e_now.head(dims).squaredNorm();
              sum_lag += e_now.head(dims).dot(e_before.head(dims));
              count += dims;
            }
          }
        }
      }
      const double expected_sd = sd.value_or(spec.noise_position_m);
      const double variance = sum_sq / count;
      EXPECT_NEAR(std::sqrt(variance), expected_sd, 0.1 * expected_sd) << dims << "D";
      EXPECT_NEAR(sum_lag / count / variance, 0.9, 0.03) << dims << "D";
    }
  }
}

TEST(CompromiseTest, ReplayRepeatsTheSendersGenuineMessageOfDelayStepsEarlier) {
  for (int dims : {2, 3}) {
    for (int delay : {20, 3}) {
      CompromiseSpec spec;
      spec.type = CompromiseType::kReplay;
      spec.process = CompromiseProcess::kBursts;
      spec.rate = 0.3;
      spec.replay_delay = delay;
      CompromisedChannel channel(spec);
      const Flight f = Fly(channel, 4, dims, 200, 8);
      int early = 0, late = 0;
      for (size_t t = 0; t < f.got.size(); ++t) {
        for (int r = 0; r < 4; ++r) {
          for (int s = 0; s < 4; ++s) {
            if (s == r || !f.got[t][r][s].compromised) continue;
            // Before `delay` steps of history exist: the oldest genuine message, step 0's.
            const int source = std::max(0, static_cast<int>(t) - delay);
            ASSERT_EQ(f.got[t][r][s].payload, f.sent[source][s]) << "step " << t;
            (static_cast<int>(t) < delay ? early : late) += 1;
          }
        }
      }
      EXPECT_GT(late, 100);
      if (delay == 20) {
        EXPECT_GT(early, 0);
      }
    }
  }
}

// For every compromised message of a link: the velocity bias and whether the position
// difference to the previous delivery matches the delivered velocity as well as the genuine
// messages do (the genuine ones obey it up to rounding).
void ExpectConsistentLie(const Flight& f, int dims, double dt,
                         const std::function<double(int)>& speed_at_run_step) {
  const int n = static_cast<int>(f.sent[0].size());
  int checked = 0;
  for (int r = 0; r < n; ++r) {
    for (int s = 0; s < n; ++s) {
      if (s == r) continue;
      const std::vector<int> k = RunSteps(f, r, s);
      for (size_t t = 1; t < k.size(); ++t) {
        if (k[t] == 0) continue;
        const Eigen::VectorXd& now = f.got[t][r][s].payload;
        const Eigen::VectorXd& before = f.got[t - 1][r][s].payload;
        const Eigen::VectorXd lie = now.tail(dims) - f.sent[t][s].tail(dims);
        EXPECT_NEAR(lie.norm(), speed_at_run_step(k[t]), 1e-9) << "k " << k[t];
        const Eigen::VectorXd genuine =
            f.sent[t][s].head(dims) - f.sent[t - 1][s].head(dims) - f.sent[t][s].tail(dims) * dt;
        const Eigen::VectorXd delivered = now.head(dims) - before.head(dims) - now.tail(dims) * dt;
        EXPECT_LT((delivered - genuine).norm(), 1e-9) << "step " << t << " k " << k[t];
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(CompromiseTest, SpoofKeepsPositionsConsistentWithTheLiedVelocity) {
  for (int dims : {2, 3}) {
    CompromiseSpec spec;
    spec.type = CompromiseType::kSpoof;
    spec.process = CompromiseProcess::kBursts;
    spec.rate = 0.3;
    CompromisedChannel channel(spec);
    const Flight f = Fly(channel, 4, dims, 200, 21);
    ExpectConsistentLie(f, dims, 0.1, [](int) { return 0.3; });
  }
}

TEST(CompromiseTest, MimicRampsItsVelocityLieThenSaturates) {
  for (int dims : {2, 3}) {
    CompromiseSpec spec;
    spec.type = CompromiseType::kMimic;
    spec.process = CompromiseProcess::kTakeover;
    spec.takeover_first = 10;
    spec.takeover_last = 20;
    CompromisedChannel channel(spec);
    const Flight f = Fly(channel, 4, dims, 200, 33);
    // 0.2 m/s^2 over 0.1 s steps reaches 0.6 m/s at the 30th step of the run.
    const auto ramp = [](int k) { return std::min(0.2 * k * 0.1, 0.6); };
    ExpectConsistentLie(f, dims, 0.1, ramp);
    // One sender lies to its three receivers to the end, long enough to reach the ceiling.
    int liars = 0, longest = 0;
    for (int s = 0; s < 4; ++s) {
      for (int r = 0; r < 4; ++r) {
        if (r == s || !f.got[199][r][s].compromised) continue;
        ++liars;
        longest = std::max(longest, RunSteps(f, r, s).back());
      }
    }
    EXPECT_EQ(liars, 3);
    EXPECT_GT(longest, 150);
  }
}

TEST(CompromiseTest, TakeoverStartsInRangeAndLastsToTheEnd) {
  for (int senders : {1, 2, 3}) {
    CompromiseSpec spec;
    spec.type = CompromiseType::kSpoof;
    spec.process = CompromiseProcess::kTakeover;
    spec.takeover_senders = senders;
    CompromisedChannel channel(spec);
    std::set<int> starts, liars;
    for (int e = 0; e < 60; ++e) {
      const Flight f = Fly(channel, 7, 2, 200, 500 + e);
      std::set<int> episode_liars;
      std::set<int> episode_starts;
      for (int s = 0; s < 7; ++s) {
        for (int r = 0; r < 7; ++r) {
          if (r == s) continue;
          int first = -1;
          for (int t = 0; t < 200; ++t) {
            const bool bad = f.got[t][r][s].compromised;
            if (bad && first < 0) first = t;
            // From its start to the end of the episode.
            if (first >= 0) {
              ASSERT_TRUE(bad) << "sender " << s << " step " << t;
            }
          }
          if (first < 0) continue;
          episode_liars.insert(s);
          episode_starts.insert(first);
        }
      }
      ASSERT_EQ(static_cast<int>(episode_liars.size()), senders);
      ASSERT_EQ(episode_starts.size(), 1u);  // the senders are taken over at once
      const int start = *episode_starts.begin();
      EXPECT_GE(start, 30);
      EXPECT_LT(start, 120);
      starts.insert(start);
      liars.insert(episode_liars.begin(), episode_liars.end());
    }
    EXPECT_EQ(liars.size(), 7u);  // the taken-over senders are drawn per episode
    EXPECT_GT(starts.size(), 30u);
  }
}

TEST(CompromiseTest, TakeoverSendersMustBeAMinorityOfTheSwarm) {
  CompromiseSpec spec;
  spec.process = CompromiseProcess::kTakeover;
  EXPECT_TRUE(ValidateCompromiseForSwarm(spec, 3).ok());
  EXPECT_THAT(ValidateCompromiseForSwarm(spec, 2),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("fewer than half")));
  spec.takeover_senders = 2;
  EXPECT_TRUE(ValidateCompromiseForSwarm(spec, 5).ok());
  EXPECT_THAT(ValidateCompromiseForSwarm(spec, 4),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("takeover_senders is 2 of a 4-drone swarm")));
  spec.takeover_senders = 0;
  EXPECT_THAT(ValidateCompromise(spec),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("takeover_senders")));
  spec.takeover_senders = 1;
  spec.takeover_first = 0;
  EXPECT_THAT(ValidateCompromise(spec),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("takeover_first")));
  spec.takeover_first = 50;
  spec.takeover_last = 50;
  EXPECT_THAT(ValidateCompromise(spec),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("takeover_last")));
  // Other processes do not count senders.
  CompromiseSpec independent;
  EXPECT_TRUE(ValidateCompromiseForSwarm(independent, 2).ok());
}

TEST(CompromiseTest, NewParametersAreValidatedAndEveryNameRoundTrips) {
  const std::vector<std::pair<std::function<void(CompromiseSpec&)>, std::string>> bad = {
      {[](CompromiseSpec& s) { s.ar1_rho = 1.0; }, "ar1_rho"},
      {[](CompromiseSpec& s) { s.ar1_position_m = -1; }, "ar1_position_m"},
      {[](CompromiseSpec& s) { s.replay_delay = 0; }, "replay_delay"},
      {[](CompromiseSpec& s) { s.dt = 0; }, "dt"},
      {[](CompromiseSpec& s) { s.drift_m_per_step = -0.1; }, "drift_m_per_step"},
      {[](CompromiseSpec& s) { s.spoof_velocity = -1; }, "spoof_velocity"},
      {[](CompromiseSpec& s) { s.mimic_max_velocity = -1; }, "mimic_max_velocity"},
  };
  for (const auto& [mutate, field] : bad) {
    CompromiseSpec spec;
    mutate(spec);
    EXPECT_THAT(ValidateCompromise(spec),
                StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr(field)));
  }
  for (CompromiseType t : kNewTypes) {
    EXPECT_EQ(*CompromiseTypeByName(CompromiseTypeName(t)), t);
  }
  for (CompromiseProcess p : kAllProcesses) {
    EXPECT_EQ(*CompromiseProcessByName(CompromiseProcessName(p)), p);
  }
  EXPECT_THAT(CompromiseTypeByName("jam"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("drift, ar1, gauss_all")));
  EXPECT_THAT(CompromiseProcessByName("poisson"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("bursts or takeover")));
}

// Messages hold only position and velocity, so noise on every component is the noise kind.
TEST(CompromiseTest, GaussAllIsTheNoiseKindDrawForDraw) {
  for (int dims : {2, 3}) {
    CompromiseSpec noise, all;
    noise.type = CompromiseType::kNoise;
    all.type = CompromiseType::kGaussAll;
    EXPECT_EQ(DeliveryChecksum(noise, dims), DeliveryChecksum(all, dims));
  }
}

TEST(CompromiseTest, NewKindsAndTakeoverGiveTheSameDeliveriesForTheSameSeed) {
  for (CompromiseType type : kNewTypes) {
    for (CompromiseProcess process : kAllProcesses) {
      CompromiseSpec spec;
      spec.type = type;
      spec.process = process;
      EXPECT_EQ(DeliveryChecksum(spec, 3), DeliveryChecksum(spec, 3));
    }
  }
}

}  // namespace
}  // namespace tif::sim
