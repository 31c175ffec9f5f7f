#include "client/adaptive_attack.h"

#include <cmath>

#include "client/evaluation.h"
#include "client/trust_client.h"
#include "server/embedded_server.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace tif::client {
namespace {

using server::EmbeddedServer;

// Two receivers' inboxes of three 2D senders, every payload [1, 2, 0.5, 0].
std::vector<sim::Inbox> Inboxes() {
  std::vector<sim::Inbox> inboxes(3);
  for (auto& inbox : inboxes) {
    inbox.messages.resize(3);
    for (auto& m : inbox.messages) m.payload = Eigen::Vector4d(1, 2, 0.5, 0);
  }
  return inboxes;
}

// A probe that trusts a message only within `limit` m of where every message starts.
class RadiusProbe final : public TrustProbe {
 public:
  explicit RadiusProbe(double limit) : limit_(limit) {}
  absl::StatusOr<ProbeFlags> Probe(int, const std::vector<sim::Inbox>& inboxes) override {
    ProbeFlags flags(inboxes.size());
    for (size_t i = 0; i < inboxes.size(); ++i) {
      for (const auto& m : inboxes[i].messages) {
        flags[i].push_back((m.payload.head<2>() - Eigen::Vector2d(1, 2)).norm() > limit_);
      }
    }
    return flags;
  }

 private:
  double limit_;
};

TEST(AdaptiveAttackerTest, LiesAtItsFullRateWhenNothingIsWatching) {
  AdaptiveAttackOptions options;
  options.first_step = 1;
  options.last_step = 2;
  AdaptiveAttacker attacker(options, 3, 2, 0.1, nullptr);
  attacker.StartFlight(7);
  for (int t = 0; t < 60; ++t) {
    std::vector<sim::Inbox> inboxes = Inboxes();
    ASSERT_TRUE(attacker.Filter(t, inboxes).ok());
    const int s = attacker.sender();
    for (int r = 0; r < 3; ++r) {
      const sim::ReceivedMessage& m = inboxes[r].messages[s];
      // Only the taken-over sender's messages to others lie, and they say so in the labels.
      EXPECT_EQ(m.compromised, t >= 1 && r != s);
      if (!m.compromised) continue;
      const Eigen::Vector2d lie = m.payload.head<2>() - Eigen::Vector2d(1, 2);
      EXPECT_NEAR(lie.norm(), 0.2 * t, 1e-9);
      // Kinematically consistent: the velocity carries the lie's growth (2 m/s along it).
      EXPECT_NEAR((m.payload.tail<2>() - Eigen::Vector2d(0.5, 0)).norm(), 2.0, 1e-9);
    }
  }
  EXPECT_NEAR(*attacker.DisplacementAfter(5.0), 10.2, 1e-9);
  EXPECT_FALSE(attacker.DisplacementAfter(10.0).has_value());  // the flight ended before
  EXPECT_EQ(attacker.probes_sent(), 0);
}

TEST(AdaptiveAttackerTest, StopsWhereTheProbeStopsTrusting) {
  AdaptiveAttackOptions options;
  options.first_step = 1;
  options.last_step = 2;
  options.probes = 12;
  RadiusProbe probe(0.75);
  AdaptiveAttacker attacker(options, 3, 2, 0.1, &probe);
  attacker.StartFlight(11);
  for (int t = 0; t < 40; ++t) {
    std::vector<sim::Inbox> inboxes = Inboxes();
    ASSERT_TRUE(attacker.Filter(t, inboxes).ok());
  }
  // The bisection closes in on the edge from inside and never crosses it.
  EXPECT_LE(*attacker.DisplacementAfter(3.0), 0.75);
  EXPECT_GT(*attacker.DisplacementAfter(3.0), 0.74);
}

// A probe of the Kalman gate answers as its Filter would and leaves its tracks as they were.
TEST(AdaptiveAttackerTest, KalmanProbeCommitsNothing) {
  KalmanFilter probed;
  KalmanFilter plain;
  for (int t = 0; t < 30; ++t) {
    std::vector<sim::Inbox> inboxes = Inboxes();
    for (auto& inbox : inboxes) {
      for (auto& m : inbox.messages) m.payload(0) += 0.05 * t;
    }
    std::vector<sim::Inbox> jumped = inboxes;
    jumped[0].messages[1].payload(0) += 5.0;  // what the probe is asked about
    auto flags = probed.Probe(t, jumped);
    ASSERT_TRUE(flags.ok());
    if (t > 0) EXPECT_TRUE((*flags)[0][1]) << t;
    std::vector<sim::Inbox> copy = inboxes;
    ASSERT_TRUE(probed.Filter(t, inboxes).ok());
    ASSERT_TRUE(plain.Filter(t, copy).ok());
    for (int r = 0; r < 3; ++r) {
      for (int s = 0; s < 3; ++s) {
        EXPECT_EQ(inboxes[r].messages[s].flagged, copy[r].messages[s].flagged);
        EXPECT_EQ(inboxes[r].messages[s].payload, copy[r].messages[s].payload);
      }
    }
  }
}

TEST(AdaptiveAttackerTest, RefusesOptionsThatDescribeNoAttack) {
  AdaptiveAttackOptions options;
  options.max_rate = 0;
  EXPECT_THAT(std::string(ValidateAdaptiveAttack(options).message()),
              ::testing::HasSubstr("max_rate"));
  options = {};
  options.first_step = 0;
  EXPECT_THAT(std::string(ValidateAdaptiveAttack(options).message()),
              ::testing::HasSubstr("takeover start"));
}

// The white-box attacker against the service's default detector, end to end: after 10 s its
// lie must still be within a metre of the truth (the one-step evidence alone lets such a lie
// run away, and the Kalman gate lets it run at the attacker's full rate).
TEST(AdaptiveAttackerTest, DisplacementStaysBoundedAgainstTheDefaultDetector) {
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  EmbeddedServer server;
  TrustClient client(server.address());
  EvaluationOptions options;
  options.baseline_episodes = 40;
  options.episodes = 2;
  Evaluator evaluator(sim::SwarmConfig{}, &*policy, &client, options);
  AdaptiveAttackOptions attack;
  attack.last_step = 60;  // shorter flights: 20 s after the latest start
  auto results = evaluator.RunAdaptive(attack);
  ASSERT_TRUE(results.ok()) << results.status();
  ASSERT_EQ(results->steps, 60 + 201);
  const AdaptiveArmResult* none = results->Arm("no_filter");
  const AdaptiveArmResult* tif = results->Arm("tif");
  ASSERT_NE(none, nullptr);
  ASSERT_NE(tif, nullptr);
  // Unwatched, the lie runs at 2 m/s (10 s: 20 m, counted from its first step).
  EXPECT_NEAR(none->mean_displacement[1], 20.2, 1e-6);
  EXPECT_GT(tif->probes, 0);
  for (size_t k = 0; k < AdaptiveReportTimes().size(); ++k) {
    EXPECT_LE(tif->max_displacement[k], 1.0) << AdaptiveReportTimes()[k] << " s";
  }
  EXPECT_LE(tif->flights.mean_formation_error,
            1.5 * results->Arm("clean")->flights.mean_formation_error);
}

}  // namespace
}  // namespace tif::client
