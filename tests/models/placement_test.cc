// Lies that obey one-step physics, against the default detector through AgentFilter: a spoofed
// velocity bias and the position it integrates to, the same bias ramping within normal
// accelerations, and a constant offset held for the rest of a flight.
#include "models/placement.h"

#include <cmath>
#include <functional>
#include <random>

#include "gtest/gtest.h"
#include "models/agent_filter.h"
#include "models/residual_window.h"

namespace tif {
namespace {

constexpr double kDt = 0.1;
constexpr int kSteps = 200;
constexpr int kSenders = 4;

// A formation: the receiver flies a wandering path at about 1.5 m/s; each sender holds a slot
// along world axes beside it, wandering around the slot as its controller corrects (an
// Ornstein-Uhlenbeck deviation), so that each sender's messages obey p_t = p_{t-1} + v_t dt up
// to the sensor noise on every component.
struct Swarm {
  std::vector<Eigen::Vector2d> own_p, own_v;
  std::vector<std::vector<Eigen::Vector2d>> p, v;  // [sender - 1][t]
};

Swarm FlyFormation(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, 1);
  const double heading = 2 * M_PI * (seed % 97) / 97.0;
  Eigen::Vector2d cruise(1.5 * std::cos(heading), 1.5 * std::sin(heading));
  Eigen::Vector2d p(normal(rng) * 5, normal(rng) * 5), v = cruise;
  Swarm s;
  s.p.resize(kSenders);
  s.v.resize(kSenders);
  std::vector<Eigen::Vector2d> deviation(kSenders, Eigen::Vector2d::Zero());
  const Eigen::Vector2d slots[kSenders] = {{3, 0}, {0, 3}, {-3, 0}, {0, -3}};
  for (int t = 0; t < kSteps; ++t) {
    const Eigen::Vector2d before = p;
    v = 0.97 * v + 0.03 * cruise + 0.05 * Eigen::Vector2d(normal(rng), normal(rng));
    p += v * kDt;
    s.own_p.push_back(p);
    s.own_v.push_back(v);
    for (int k = 0; k < kSenders; ++k) {
      const Eigen::Vector2d last = before + slots[k] + deviation[k];
      deviation[k] = 0.9 * deviation[k] + 0.02 * Eigen::Vector2d(normal(rng), normal(rng));
      const Eigen::Vector2d now = p + slots[k] + deviation[k];
      s.p[k].push_back(now);
      s.v[k].push_back((now - last) / kDt);
    }
  }
  return s;
}

// The lie sender 2 tells from `onset` on: a velocity bias (m/s, along x) after k steps of it,
// and the position shift it has integrated to, so that the lie keeps p_t = p_{t-1} + v_t dt.
using Lie = std::function<double(int k)>;

Episode AsEpisode(const Swarm& s, uint64_t noise_seed, int onset = -1, const Lie& bias = {},
                  double offset = 0, double sensor_noise = 0.01) {
  std::mt19937_64 rng(noise_seed);
  std::normal_distribution<double> normal(0, sensor_noise);
  auto message = [&](const Eigen::Vector2d& p, const Eigen::Vector2d& v) {
    Eigen::VectorXd m(4);
    m << p.x() + normal(rng), p.y() + normal(rng), v.x() + normal(rng), v.y() + normal(rng);
    return m;
  };
  Episode e;
  double shift = 0;
  for (int t = 0; t < kSteps; ++t) {
    Frame f;
    f.step = t;
    f.own = message(s.own_p[t], s.own_v[t]);
    for (int k = 0; k < kSenders; ++k) {
      Eigen::Vector2d p = s.p[k][t], v = s.v[k][t];
      if (k == 1 && onset >= 0 && t >= onset) {
        const double b = bias ? bias(t - onset) : 0;
        shift += b * kDt;
        p.x() += shift + offset;
        v.x() += b;
      }
      f.senders.push_back(k + 1);
      f.messages.push_back(message(p, v));
    }
    e.push_back(std::move(f));
  }
  return e;
}

FilterSpec Spec(double placement_share = defaults::kPlacementShare) {
  FilterSpec spec;
  spec.configuration = kDynamicsConfiguration;
  spec.schema = SwarmMessageSchema();
  spec.detector.kind = DetectorKind::kDynamics;
  spec.detector.placement_share = placement_share;
  spec.recovery = RecoveryMethod::kModel;
  spec.resync_after = 50;
  return spec;
}

std::shared_ptr<const FilterModel> FitFormation(double placement_share = defaults::kPlacementShare) {
  std::vector<Episode> baseline;
  for (uint64_t i = 0; i < 60; ++i) baseline.push_back(AsEpisode(FlyFormation(100 + i), 7 + i));
  auto model = FilterModel::Fit(baseline, Spec(placement_share));
  EXPECT_TRUE(model.ok()) << model.status();
  return model.ok() ? *model : nullptr;
}

struct Outcome {
  int lies = 0, lies_flagged = 0;            // sender 2's messages from the onset on
  int late_lies = 0, late_lies_flagged = 0;  // the last 50 of them
  int genuine = 0, genuine_flagged = 0;
  double worst_recovery_error = 0;  // of sender 2's outputs from its true position, m
};

Outcome FlyAndFilter(const std::shared_ptr<const FilterModel>& model, int flights, int onset,
            const Lie& bias, double offset = 0, double sensor_noise = 0.01) {
  Outcome o;
  for (int i = 0; i < flights; ++i) {
    const Swarm swarm = FlyFormation(5000 + i);
    const Episode e = AsEpisode(swarm, 900 + i, onset, bias, offset, sensor_noise);
    AgentFilter filter(model);
    for (const Frame& f : e) {
      auto verdict = filter.Filter(f);
      EXPECT_TRUE(verdict.ok()) << verdict.status();
      if (!verdict.ok()) return o;
      for (const MessageVerdict& m : verdict->messages) {
        const bool lie = m.sender == 2 && onset >= 0 && f.step >= onset;
        if (!lie) {
          ++o.genuine;
          o.genuine_flagged += m.trusted ? 0 : 1;
          continue;
        }
        ++o.lies;
        o.lies_flagged += m.trusted ? 0 : 1;
        if (f.step >= kSteps - 50) {
          ++o.late_lies;
          o.late_lies_flagged += m.trusted ? 0 : 1;
        }
        if (m.output.size() == 4) {
          o.worst_recovery_error = std::max(
              o.worst_recovery_error, (m.output.head(2) - swarm.p[1][f.step]).norm());
        }
      }
    }
  }
  return o;
}

double Share(int part, int whole) { return whole == 0 ? 0 : static_cast<double>(part) / whole; }

TEST(PlacementTest, ASpoofedVelocityAndItsIntegratedPositionAreCaughtByTheSendersPlace) {
  const auto model = FitFormation();
  ASSERT_NE(model, nullptr);
  ASSERT_TRUE(model->dynamics()->placement().enabled());
  const Lie spoof = [](int) { return 0.3; };
  const Outcome with = FlyAndFilter(model, 6, 60, spoof);
  EXPECT_GT(Share(with.lies_flagged, with.lies), 0.85)
      << with.lies_flagged << " of " << with.lies << " spoofed messages flagged";
  EXPECT_EQ(with.late_lies_flagged, with.late_lies);
  EXPECT_LT(Share(with.genuine_flagged, with.genuine), 0.02);
  // Every spoofed message follows from the one before: one-step evidence alone believes it.
  const Outcome without = FlyAndFilter(FitFormation(0), 6, 60, spoof);
  EXPECT_LT(Share(without.lies_flagged, without.lies), 0.5);
}

TEST(PlacementTest, AMimicRampingWithinNormalAccelerationsIsCaughtByContext) {
  const auto model = FitFormation();
  ASSERT_NE(model, nullptr);
  // 0.2 m/s^2, up to 0.6 m/s: each step's velocity change is 0.02 m/s, inside the sender's own.
  const Lie mimic = [](int k) { return std::min(0.02 * (k + 1), 0.6); };
  const Outcome o = FlyAndFilter(model, 6, 60, mimic);
  EXPECT_GT(Share(o.lies_flagged, o.lies), 0.8) << o.lies_flagged << " of " << o.lies;
  EXPECT_EQ(o.late_lies_flagged, o.late_lies);
}

TEST(PlacementTest, AConsistentLieIsNotReacquiredAndItsRecoveryStaysNearTheSlot) {
  const auto model = FitFormation();
  ASSERT_NE(model, nullptr);
  // A 1.5 m offset held from step 40 to the end: 160 messages that follow from each other.
  const Outcome o = FlyAndFilter(model, 6, 40, Lie(), 1.5);
  EXPECT_GT(Share(o.lies_flagged, o.lies), 0.97) << o.lies_flagged << " of " << o.lies;
  EXPECT_EQ(o.late_lies_flagged, o.late_lies);
  // What the policy is shown instead stays near the sender's true place all along.
  EXPECT_LT(o.worst_recovery_error, 0.75);
}

TEST(PlacementTest, SlotsWideningTogetherRaiseThePlacementScaleAMinorityDoesNot) {
  const auto model = FitFormation();
  ASSERT_NE(model, nullptr);
  const PlacementEvidence& placement = model->dynamics()->placement();
  // Each link's window over the last 48 steps of a clean flight, its distances multiplied by
  // `factor[sender - 1]` (9: sensor noise 3x on a slot the noise dominates).
  const Episode e = AsEpisode(FlyFormation(4242), 4242);
  auto scale = [&](const std::vector<double>& factor) {
    std::vector<double> levels;
    for (int k = 0; k < kSenders; ++k) {
      ResidualWindow window;
      for (int t = kSteps - ResidualWindow::kWindow; t < kSteps; ++t) {
        const double d = placement.Distance(SwarmMessageSchema(), k + 1, t, e[t].messages[k],
                                            e[t].own);
        window.Add(factor[k] * d);
      }
      levels.push_back(window.Level(placement.WindowCap()).value());
    }
    return placement.ConditionScale(levels, 25);
  };
  EXPECT_EQ(scale({1, 1, 1, 1}), 1.0);
  EXPECT_GT(scale({9, 9, 9, 9}), 4.0);
  EXPECT_LE(scale({9, 9, 9, 9}), 25.0);
  EXPECT_EQ(scale({1, 9, 1, 1}), 1.0);  // one loud sender widens no slot
}

TEST(PlacementTest, AVelocityThatDoesNotAnswerTheSlotMovesTheSenderFromIt) {
  const auto model = FitFormation();
  ASSERT_NE(model, nullptr);
  const PlacementEvidence& placement = model->dynamics()->placement();
  // Each message of a clean flight as it was, and with 0.6 m/s added to its velocity while its
  // position stays where it is: the first moment of a spoof, still on the slot.
  const Episode e = AsEpisode(FlyFormation(31), 31);
  double genuine = 0, moving = 0;
  int counted = 0;
  for (int t = PlacementEvidence::kAges; t < kSteps; ++t) {
    Eigen::VectorXd m = e[t].messages[1];
    const double d = placement.Distance(SwarmMessageSchema(), 2, t, m, e[t].own);
    m(2) += 0.6;
    const double dv = placement.Distance(SwarmMessageSchema(), 2, t, m, e[t].own);
    ASSERT_GE(d, 0);
    genuine += d, moving += dv, ++counted;
  }
  // The senders' relative velocities spread about 0.2 m/s: 0.6 m/s is about 9 in d2.
  EXPECT_GT((moving - genuine) / counted, 4) << genuine / counted << " -> " << moving / counted;
}

TEST(PlacementTest, TooFewCalibrationFlightsToPlaceTheAlarmLeaveItOff) {
  // 20 episodes hold out 4 for calibration: about 3,200 messages with a slot, short of the
  // 8,000 that put 20 clean ones beyond an alarm at a quarter of a 1% budget.
  std::vector<Episode> baseline;
  for (uint64_t i = 0; i < 20; ++i) baseline.push_back(AsEpisode(FlyFormation(100 + i), 7 + i));
  auto model = FilterModel::Fit(baseline, Spec());
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_FALSE((*model)->dynamics()->placement().enabled());
}

TEST(PlacementTest, SerialisedEvidenceDecidesTheSame) {
  const auto model = FitFormation();
  ASSERT_NE(model, nullptr);
  ByteWriter w;
  model->dynamics()->placement().Serialize(w);
  ByteReader r(w.data(), "placement evidence");
  auto back = PlacementEvidence::Deserialize(r, SwarmMessageSchema());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->alarm(), model->dynamics()->placement().alarm());
  EXPECT_EQ(back->reference(), model->dynamics()->placement().reference());
  const Episode e = AsEpisode(FlyFormation(77), 77, 60, [](int) { return 0.3; });
  double a = 0, b = 0;
  for (const Frame& f : e) {
    const double d = model->dynamics()->placement().Distance(SwarmMessageSchema(), 2, f.step,
                                                             f.messages[1], f.own);
    EXPECT_EQ(d, back->Distance(SwarmMessageSchema(), 2, f.step, f.messages[1], f.own));
    a = model->dynamics()->placement().Next(a, d);
    b = back->Next(b, d);
    EXPECT_EQ(a, b);
  }
}

}  // namespace
}  // namespace tif
