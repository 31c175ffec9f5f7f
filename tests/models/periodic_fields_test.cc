#include "models/periodic_fields.h"

#include <cmath>
#include <random>
#include <vector>

#include "gtest/gtest.h"
#include "models/dynamics_model.h"
#include "models/recovery.h"

namespace tif {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDt = 0.1;

// A message layout with two extra fields after the kinematics: [x, y, vx, vy, a, b].
MessageSchema SixFieldSchema() { return MessageSchema{6, 2, 0, 2, kDt}; }

double WrapPi(double a) { return a - 2 * kPi * std::floor((a + kPi) / (2 * kPi)); }

// Consecutive message pairs (as columns) of one sequence of `extra` values in fields 4 and 5
// (field 5 given by `other`), the kinematic fields zero.
struct Pairs {
  Eigen::MatrixXd previous, next;
};
Pairs PairsOf(const std::vector<double>& a, const std::vector<double>& b) {
  const Eigen::Index n = static_cast<Eigen::Index>(a.size()) - 1;
  Pairs out{Eigen::MatrixXd::Zero(6, n), Eigen::MatrixXd::Zero(6, n)};
  for (Eigen::Index i = 0; i < n; ++i) {
    out.previous(4, i) = a[i];
    out.next(4, i) = a[i + 1];
    out.previous(5, i) = b[i];
    out.next(5, i) = b[i + 1];
  }
  return out;
}

// The periodic fields of a heading in field 4 that turns 0.3 rad a step (field 5 constant).
PeriodicFields TurningHeadingFields() {
  std::vector<double> heading;
  for (int t = 0; t < 5000; ++t) heading.push_back(WrapPi(0.3 * t));
  const Pairs p = PairsOf(heading, std::vector<double>(5000, 1.0));
  return PeriodicFields::Find(p.previous, p.next, SixFieldSchema());
}

TEST(PeriodicFieldsTest, AHeadingInRadiansWrapsAtTwoPiAndACounterAtItsModulus) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0, 1);
  std::vector<double> heading, counter;
  double theta = 0, rate = 0.6;
  for (int t = 0; t < 20000; ++t) {
    if (t % 200 == 0) rate = -rate;  // turning one way, then the other
    theta += rate * kDt;
    heading.push_back(WrapPi(theta + 0.02 * normal(rng)));
    counter.push_back(static_cast<double>(t % 256));
  }
  const Pairs p = PairsOf(heading, counter);
  const PeriodicFields found = PeriodicFields::Find(p.previous, p.next, SixFieldSchema());
  ASSERT_EQ(found.fields().size(), 2u);
  EXPECT_EQ(found.fields()[0].index, 4);
  EXPECT_NEAR(found.fields()[0].period, 2 * kPi, 1e-3);
  EXPECT_NEAR(found.fields()[0].low, -kPi, 1e-3);
  EXPECT_EQ(found.fields()[1].index, 5);
  EXPECT_EQ(found.fields()[1].period, 256);
  EXPECT_EQ(found.fields()[1].low, 0);
}

TEST(PeriodicFieldsTest, LevelsClocksConstantsAndNoiseAreNotPeriodic) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> normal(0, 1);
  std::uniform_real_distribution<double> uniform(0, 1);
  std::vector<double> battery, clock, constant, noise;
  for (int t = 0; t < 5000; ++t) {
    battery.push_back(100 - 0.003 * t + 0.05 * normal(rng));  // drains, never jumps back
    clock.push_back(t * kDt);
    constant.push_back(7);
    noise.push_back(uniform(rng));  // spread over its range: large changes everywhere
  }
  const MessageSchema schema = SixFieldSchema();
  const Pairs levels = PairsOf(battery, clock);
  EXPECT_TRUE(PeriodicFields::Find(levels.previous, levels.next, schema).empty());
  const Pairs rest = PairsOf(constant, noise);
  EXPECT_TRUE(PeriodicFields::Find(rest.previous, rest.next, schema).empty());
}

TEST(PeriodicFieldsTest, TheKinematicBlocksAreNeverPeriodic) {
  // A position that wraps like a heading (a toroidal arena) is still a position.
  std::vector<double> heading;
  for (int t = 0; t < 5000; ++t) heading.push_back(WrapPi(0.3 * t));
  Pairs p = PairsOf(heading, heading);
  p.previous.row(0) = p.previous.row(4);
  p.next.row(0) = p.next.row(4);
  const PeriodicFields found = PeriodicFields::Find(p.previous, p.next, SixFieldSchema());
  for (const PeriodicField& f : found.fields()) EXPECT_GE(f.index, 4);
}

TEST(PeriodicFieldsTest, DifferencesGoTheShortWayRoundAndValuesStayInTheRange) {
  const PeriodicFields found = TurningHeadingFields();
  ASSERT_EQ(found.fields().size(), 1u);
  Eigen::VectorXd difference = Eigen::VectorXd::Zero(6);
  difference[4] = (-kPi + 0.1) - (kPi - 0.1);  // across the end: 0.2 rad, not -2 pi + 0.2
  difference[5] = -6;                           // not periodic: left alone
  found.WrapDifference(difference);
  EXPECT_NEAR(difference[4], 0.2, 1e-3);
  EXPECT_EQ(difference[5], -6);
  Eigen::VectorXd estimate = Eigen::VectorXd::Zero(6);
  estimate[4] = kPi + 0.5;  // a prediction carried past the end
  found.WrapValues(estimate);
  EXPECT_NEAR(estimate[4], -kPi + 0.5, 1e-3);
}

// The paper's recoveries (recovery.h) of a heading crossing pi: the average of the last
// headings and the trend of the last two, the short way round and within the range. Taken as
// plain numbers the average of 3.10, 3.12, 3.14, -3.14 and -3.12 is 0.62, the opposite way.
TEST(PeriodicFieldsTest, AHistoricalAverageOrTrendOfAHeadingAcrossPiGoesTheShortWayRound) {
  const PeriodicFields found = TurningHeadingFields();
  ASSERT_EQ(found.fields().size(), 1u);
  SenderHistory history(5);
  int64_t step = 0;
  for (const double h : {3.10, 3.12, 3.14, WrapPi(3.16), WrapPi(3.18)}) {
    Eigen::VectorXd m = Eigen::VectorXd::Zero(6);
    m[4] = h;
    history.AddTrusted(step++, m);
  }
  const auto average =
      history.Recover(RecoveryMethod::kHistoricalAverage, step, SixFieldSchema(), &found);
  ASSERT_TRUE(average.has_value());
  EXPECT_NEAR(WrapPi((*average)[4] - 3.14), 0, 1e-9);
  EXPECT_GE((*average)[4], -kPi);
  EXPECT_LT((*average)[4], kPi);
  const auto trend =
      history.Recover(RecoveryMethod::kTrendExtrapolation, step, SixFieldSchema(), &found);
  ASSERT_TRUE(trend.has_value());
  EXPECT_NEAR((*trend)[4], WrapPi(3.20), 1e-9);
}

TEST(PeriodicFieldsTest, StoredFieldsOutsideAMessageOrInsideTheKinematicsAreRefused) {
  std::vector<double> heading;
  for (int t = 0; t < 5000; ++t) heading.push_back(WrapPi(0.3 * t));
  const Pairs p = PairsOf(heading, std::vector<double>(5000, 1.0));
  const PeriodicFields found = PeriodicFields::Find(p.previous, p.next, SixFieldSchema());
  EXPECT_TRUE(found.Validate(SixFieldSchema()).ok());
  // Field 4 is outside a four-field message, and inside a velocity block at [3, 5).
  EXPECT_FALSE(found.Validate(MessageSchema{4, 2, 0, 2, kDt}).ok());
  EXPECT_FALSE(found.Validate(MessageSchema{6, 2, 0, 3, kDt}).ok());
}

// A sender on a curving path at 1 m/s whose messages carry its heading, [x, y, vx, vy, yaw]
// (yaw in [-pi, pi), sensor noise on everything), as a telemetry layout does.
LinkSequence HeadingFlight(uint64_t seed, int steps, bool with_heading) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, 1);
  // Turning at about 1.2 rad/s one way or the other: 3 to 4 crossings of pi in 200 steps.
  const double turn = seed % 2 == 0 ? 1.2 : -1.2;
  double theta = 2 * kPi * static_cast<double>(seed % 97) / 97.0, rate = turn;
  Eigen::Vector2d p(normal(rng), normal(rng));
  LinkSequence s;
  s.sender = 1;
  for (int t = 0; t < steps; ++t) {
    rate = turn + 0.9 * (rate - turn) + 0.1 * normal(rng);
    theta += rate * kDt;
    const Eigen::Vector2d v(std::cos(theta), std::sin(theta));
    p += v * kDt;
    Eigen::VectorXd m(with_heading ? 5 : 4);
    m.head(4) << p.x() + 0.02 * normal(rng), p.y() + 0.02 * normal(rng),
        v.x() + 0.02 * normal(rng), v.y() + 0.02 * normal(rng);
    if (with_heading) m[4] = WrapPi(theta + 0.02 * normal(rng));
    s.steps.push_back(t);
    s.messages.push_back(m);
  }
  return s;
}

std::vector<LinkSequence> HeadingFlights(uint64_t first, int count, bool with_heading) {
  std::vector<LinkSequence> out;
  for (int i = 0; i < count; ++i) out.push_back(HeadingFlight(first + i, 200, with_heading));
  return out;
}

TEST(PeriodicFieldsTest, ARecoveredHeadingStaysInItsRange) {
  // A trusted message just past pi moves the track's heading past pi (the innovation taken the
  // short way round); a position lie at the next step is recovered from that state, and what
  // the policy is shown must hold the heading as the sender's messages do, in [-pi, pi).
  auto model = DynamicsModel::Fit(HeadingFlights(1, 40, true), HeadingFlights(500, 60, true),
                                  MessageSchema{5, 2, 0, 2, kDt}, {});
  ASSERT_TRUE(model.ok()) << model.status();
  const LinkSequence s = HeadingFlight(900, 200, true);  // turning left: crosses pi upwards
  const Eigen::VectorXd no_own;
  int crossings = 0;
  for (size_t c = 1; c + 1 < s.messages.size(); ++c) {
    if (!(s.messages[c - 1][4] > 2.5 && s.messages[c][4] < -2.5)) continue;
    SenderTrack track;
    for (size_t i = 0; i <= c; ++i) {
      const TrackAssessment a = track.Assess(**model, 1, s.steps[i], s.messages[i], no_own);
      track.Commit(**model, s.steps[i], s.messages[i], a, true);
    }
    Eigen::VectorXd lie = s.messages[c + 1];
    lie[0] += 5;
    const TrackAssessment a = track.Assess(**model, 1, s.steps[c + 1], lie, no_own);
    ASSERT_FALSE(a.trusted) << "step " << c + 1;
    EXPECT_GE(a.estimate[4], -kPi - 1e-3) << "step " << c + 1;
    EXPECT_LT(a.estimate[4], kPi + 1e-3) << "step " << c + 1;
    EXPECT_LT(std::abs(WrapPi(a.estimate[4] - s.messages[c + 1][4])), 0.3) << "step " << c + 1;
    ++crossings;
  }
  EXPECT_GE(crossings, 2);
}

TEST(PeriodicFieldsTest, AHeadingThatWrapsCostsTheDynamicsGateNothing) {
  // Without the wrap taken the short way round, each crossing of pi (about 2% of the messages
  // here, twice the budget) is the largest change the baseline shows and the calibrated gate
  // has to let most through: the threshold came out several times the kinematic one.
  const MessageSchema with{5, 2, 0, 2, kDt};
  auto heading = DynamicsModel::Fit(HeadingFlights(1, 40, true), HeadingFlights(500, 60, true),
                                    with, {});
  auto plain = DynamicsModel::Fit(HeadingFlights(1, 40, false), HeadingFlights(500, 60, false),
                                  SwarmMessageSchema(), {});
  ASSERT_TRUE(heading.ok() && plain.ok()) << heading.status() << plain.status();
  // One more dimension of honest noise: a slightly larger threshold, not a multiple.
  EXPECT_LT((*heading)->threshold(), 1.5 * (*plain)->threshold())
      << "kinematic threshold " << (*plain)->threshold();
  ASSERT_EQ((*heading)->periodic().fields().size(), 1u);
  EXPECT_EQ((*heading)->periodic().fields()[0].index, 4);
  EXPECT_NEAR((*heading)->periodic().fields()[0].period, 2 * kPi, 0.01);
  // A stored model keeps its periodic fields.
  ByteWriter w;
  (*heading)->Serialize(w);
  ByteReader r(w.data(), "model");
  auto loaded = DynamicsModel::Deserialize(r);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_EQ((*loaded)->periodic().fields().size(), 1u);
  EXPECT_EQ((*loaded)->periodic().fields()[0].period, (*heading)->periodic().fields()[0].period);
}

}  // namespace
}  // namespace tif
