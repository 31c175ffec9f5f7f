#include "models/dynamics_model.h"

#include <cmath>
#include <limits>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/agent_filter.h"
#include "models/detector_defaults.h"

namespace tif {
namespace {

constexpr double kDt = 0.1;

// A sender flying p_t = p_{t-1} + v_t dt with a velocity that wanders (Gaussian changes of
// `accel_std` per step) around a cruise velocity, as the simulator's messages do; the broadcast
// carries optional Gaussian sensor noise.
// With `from_rest`, the sender hovers at its first message and jumps to its cruise velocity at
// the next step, as the simulator's drones do when a flight starts.
LinkSequence Flight(uint64_t seed, int steps, double accel_std = 0.1, double noise_p = 0,
                    double noise_v = 0, int sender = 1, bool from_rest = false) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, 1);
  Eigen::Vector2d p(normal(rng) * 10, normal(rng) * 10);
  Eigen::Vector2d v(normal(rng), normal(rng));
  const Eigen::Vector2d cruise = v;
  if (from_rest) v.setZero();
  LinkSequence s;
  s.sender = sender;
  for (int t = 0; t < steps; ++t) {
    if (t > 0) {
      if (from_rest && t == 1) v = cruise;
      v = 0.95 * v + accel_std * Eigen::Vector2d(normal(rng), normal(rng));
      p += v * kDt;
    }
    Eigen::VectorXd m(4);
    m << p.x() + noise_p * normal(rng), p.y() + noise_p * normal(rng),
        v.x() + noise_v * normal(rng), v.y() + noise_v * normal(rng);
    s.steps.push_back(t);
    s.messages.push_back(m);
  }
  return s;
}

std::vector<LinkSequence> Flights(uint64_t first_seed, int count, int steps, double accel_std = 0.1,
                                  double noise_p = 0, double noise_v = 0, bool from_rest = false) {
  std::vector<LinkSequence> out;
  for (int i = 0; i < count; ++i) {
    out.push_back(Flight(first_seed + i, steps, accel_std, noise_p, noise_v, 1, from_rest));
  }
  return out;
}

// The variance the model gives the direction x - dt * vx (in the noiseless simulator, zero).
double RelationVariance(const DynamicsModel& m) {
  Eigen::Vector4d u(1, 0, -kDt, 0);
  return u.dot(m.noise() * u);
}

// What happens to one sender's messages run through a track, committing its own decisions.
std::vector<bool> TrustedRun(const DynamicsModel& model, const LinkSequence& s) {
  SenderTrack track;
  std::vector<bool> trusted;
  const Eigen::VectorXd no_own;
  for (size_t i = 0; i < s.messages.size(); ++i) {
    const TrackAssessment a = track.Assess(model, s.sender, s.steps[i], s.messages[i], no_own);
    trusted.push_back(a.trusted);
    track.Commit(model, s.steps[i], s.messages[i], a, a.trusted);
  }
  return trusted;
}

// 100 fresh flights (sensor noise `noise`) through tracks that commit their own decisions: the
// share of messages flagged is the 1% budget, within half a point.
void ExpectTheBudgetOnFreshFlights(const DynamicsModel& model, double noise) {
  int flagged = 0, total = 0;
  for (const LinkSequence& s : Flights(50000, 100, 200, 0.1, noise, noise)) {
    const std::vector<bool> trusted = TrustedRun(model, s);
    for (size_t i = 1; i < trusted.size(); ++i, ++total) flagged += trusted[i] ? 0 : 1;
  }
  const double rate = static_cast<double>(flagged) / total;
  EXPECT_GT(rate, 0.005) << flagged << " of " << total;
  EXPECT_LT(rate, 0.015) << flagged << " of " << total;
}

TEST(DynamicsModelTest, LearnsThatPositionAdvancesByTheNewVelocity) {
  auto model = DynamicsModel::Fit(Flights(1, 40, 200), {}, SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  // The position predicted from the previous message's velocity (F), and the exact relation
  // p_t - p_{t-1} - dt v_t = 0 as a direction of (almost) no residual variance in Q.
  EXPECT_NEAR((*model)->transition()(0, 2), kDt * 0.95, 0.01);
  EXPECT_NEAR((*model)->transition()(2, 2), 0.95, 0.02);
  EXPECT_LT(RelationVariance(**model), 1e-9 * (*model)->noise()(2, 2));
  EXPECT_GT((*model)->noise()(2, 2), 0.005);  // the velocity change is real: 0.1^2
}

TEST(DynamicsModelTest, LearnsTheResidualScaleOfNoisyMessages) {
  const double noise_p = 0.05, noise_v = 0.05;
  auto model = DynamicsModel::Fit(Flights(1, 40, 200, 0.1, noise_p, noise_v), {},
                                  SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  // x_t - x_{t-1} - dt vx_t carries the noise of two positions and one velocity.
  const double expected = 2 * noise_p * noise_p + kDt * kDt * noise_v * noise_v;
  EXPECT_NEAR(RelationVariance(**model), expected, 0.1 * expected);
}

TEST(DynamicsModelTest, TheBudgetHoldsOnFreshFlights) {
  DynamicsOptions options;
  options.false_alarm_budget = 0.01;
  const double noise = 0.02;  // so that the Gaussian model is the right one
  auto model = DynamicsModel::Fit(Flights(1, 40, 200, 0.1, noise, noise),
                                  Flights(1000, 60, 200, 0.1, noise, noise), SwarmMessageSchema(),
                                  options);
  ASSERT_TRUE(model.ok()) << model.status();
  ExpectTheBudgetOnFreshFlights(**model, noise);
}

// The settled sequence (DynamicsModel::SettledStep) is the covariance side of a trusted track's
// steps computed once: a track on it decides bit for bit as one that computes its own at every
// step (a fresh TrackPrediction makes a track do that), through a burst that takes it off the
// sequence and past the sequence's last entry, with sensor noise and without.
TEST(DynamicsModelTest, ATrackOnTheSettledSequenceDecidesBitForBitAsOneThatComputesItsOwn) {
  for (const double noise : {0.0, 0.02}) {
    auto model = DynamicsModel::Fit(Flights(1, 40, 200, 0.1, noise, noise), {},
                                    SwarmMessageSchema(), {});
    ASSERT_TRUE(model.ok()) << model.status();
    if (noise > 0) {
      ASSERT_TRUE((*model)->has_measurement_noise());
    }
    const Eigen::VectorXd no_own;
    int on_sequence = 0;
    for (LinkSequence s : Flights(70000, 5, 320, 0.1, noise, noise)) {
      for (int t = 100; t < 108; ++t) s.messages[t](0) += 1.0;
      SenderTrack cached, computed;
      for (size_t i = 0; i < s.messages.size(); ++i) {
        TrackPrediction fresh;
        const TrackAssessment a =
            cached.Assess(**model, s.sender, s.steps[i], s.messages[i], no_own);
        const TrackAssessment b =
            computed.Assess(**model, s.sender, s.steps[i], s.messages[i], no_own, &fresh);
        ASSERT_EQ(a.distance, b.distance) << "noise " << noise << ", message " << i;
        ASSERT_EQ(a.trusted, b.trusted) << i;
        ASSERT_TRUE(a.updated_mean == b.updated_mean) << i;
        ASSERT_TRUE(a.estimate == b.estimate) << i;
        if (const auto* settled = (*model)->settled_step(a.settled)) {
          ++on_sequence;
          if ((*model)->has_measurement_noise()) {
            ASSERT_TRUE(settled->updated == b.updated_covariance) << i;
          }
        }
        cached.Commit(**model, s.steps[i], s.messages[i], a, a.trusted);
        computed.Commit(**model, s.steps[i], s.messages[i], b, b.trusted);
      }
    }
    // Before the burst, every flight is on it (the burst takes a track off for good).
    EXPECT_GT(on_sequence, 300) << "noise " << noise;
  }
}

TEST(DynamicsModelTest, ABigBaselineIsSampledAndTheBudgetStillHolds) {
  // 300 calibration flights (59,700 judged messages) are more than a calibration run takes
  // (25,000, whole sequences drawn at random), and 200 fit flights more horizon starting points
  // than the fit uses: a sample, the same on every fit, that still holds the budget.
  DynamicsOptions options;
  options.false_alarm_budget = 0.01;
  const double noise = 0.02;
  const std::vector<LinkSequence> fit = Flights(1, 200, 200, 0.1, noise, noise);
  const std::vector<LinkSequence> calibration = Flights(1000, 300, 200, 0.1, noise, noise);
  auto model = DynamicsModel::Fit(fit, calibration, SwarmMessageSchema(), options);
  auto again = DynamicsModel::Fit(fit, calibration, SwarmMessageSchema(), options);
  ASSERT_TRUE(model.ok() && again.ok()) << model.status();
  // 25,000 messages of whole 200-message sequences, of which all but each sequence's first are
  // judged against a track.
  EXPECT_LE((*model)->calibration_messages(), 25000);
  EXPECT_GE((*model)->calibration_messages(), 24000);
  EXPECT_EQ((*model)->threshold(), (*again)->threshold());
  EXPECT_EQ((*model)->HorizonScale(10), (*again)->HorizonScale(10));
  ExpectTheBudgetOnFreshFlights(**model, noise);
}

TEST(DynamicsModelTest, APersistentOffsetIsFlaggedAtOnceAndStaysFlagged) {
  auto model = DynamicsModel::Fit(Flights(1, 40, 200), {}, SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  LinkSequence s = Flight(777, 150);
  // From step 60, positions are 1 m off (velocities genuine): the chain between offset messages
  // holds, so only a reference that stays on the true path can see it.
  for (size_t i = 60; i < 100; ++i) s.messages[i](0) += 1.0;
  const std::vector<bool> trusted = TrustedRun(**model, s);
  for (int t = 60; t < 100; ++t) EXPECT_FALSE(trusted[t]) << "step " << t;
  // and the sender is trusted again soon after the offset ends.
  int trusted_after = 0;
  for (int t = 100; t < 150; ++t) trusted_after += trusted[t] ? 1 : 0;
  EXPECT_GE(trusted_after, 45);
}

TEST(DynamicsModelTest, OneOddMessageDoesNotStartACascade) {
  auto model = DynamicsModel::Fit(Flights(1, 40, 200), {}, SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  int extra = 0;
  for (uint64_t seed = 900; seed < 920; ++seed) {
    const LinkSequence clean = Flight(seed, 120);
    LinkSequence s = clean;
    s.messages[50](0) += 3.0;  // one corrupted message
    s.messages[50](3) -= 2.0;
    const std::vector<bool> trusted = TrustedRun(**model, s);
    const std::vector<bool> trusted_clean = TrustedRun(**model, clean);
    EXPECT_FALSE(trusted[50]);
    // The false alarms after it are the clean flight's own (1% of messages), not a cascade.
    for (int t = 51; t < 120; ++t) extra += (trusted_clean[t] ? 0 : -1) + (trusted[t] ? 0 : 1);
  }
  EXPECT_LE(extra, 1);
}

TEST(DynamicsModelTest, RecoversAnOffsetSendersTruePositionFromItsVelocities) {
  auto model = DynamicsModel::Fit(Flights(1, 40, 200), {}, SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  const LinkSequence truth = Flight(4242, 100);
  LinkSequence s = truth;
  for (size_t i = 40; i < 70; ++i) s.messages[i](1) -= 4.0;
  SenderTrack track;
  const Eigen::VectorXd no_own;
  double worst = 0;
  for (size_t i = 0; i < s.messages.size(); ++i) {
    const TrackAssessment a = track.Assess(**model, 1, s.steps[i], s.messages[i], no_own);
    if (i >= 41 && i < 70) {
      ASSERT_FALSE(a.trusted);
      worst = std::max(worst, (a.estimate.head<2>() - truth.messages[i].head<2>()).norm());
    }
    track.Commit(**model, s.steps[i], s.messages[i], a, a.trusted);
  }
  EXPECT_LT(worst, 0.05);  // constant-velocity extrapolation over 30 steps is off by metres
}

TEST(DynamicsModelTest, FlightsThatStartAtRestCostNoFalseAlarmsAtTheStart) {
  auto model = DynamicsModel::Fit(Flights(1, 120, 100, 0.1, 0, 0, true),
                                  Flights(1000, 60, 100, 0.1, 0, 0, true), SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  // The jump to cruise speed is hundreds of one-step spreads; the model learns that it is how
  // flights begin, and only then.
  EXPECT_GT((*model)->StartScale(1), 10);
  EXPECT_EQ((*model)->StartScale(60), 1);
  int flagged_at_start = 0, flagged_later = 0, later = 0;
  for (const LinkSequence& s : Flights(60000, 100, 100, 0.1, 0, 0, true)) {
    const std::vector<bool> trusted = TrustedRun(**model, s);
    for (int t = 1; t <= 5; ++t) flagged_at_start += trusted[t] ? 0 : 1;
    for (size_t t = 6; t < trusted.size(); ++t, ++later) flagged_later += trusted[t] ? 0 : 1;
  }
  EXPECT_LE(flagged_at_start, 5) << "of 500 messages in the first five steps";
  EXPECT_LT(static_cast<double>(flagged_later) / later, 0.02);
}

// A sender whose acceleration persists over steps (it ramps towards a new command, as an
// acceleration-limited drone does), with sensor noise on what it broadcasts.
std::vector<LinkSequence> RampingFlights(uint64_t first_seed, int count, int steps, double noise) {
  std::vector<LinkSequence> out;
  for (int i = 0; i < count; ++i) {
    std::mt19937_64 rng(first_seed + i);
    std::normal_distribution<double> normal(0, 1);
    Eigen::Vector2d p(normal(rng) * 10, normal(rng) * 10), v(normal(rng), normal(rng));
    Eigen::Vector2d a = Eigen::Vector2d::Zero();
    LinkSequence s;
    s.sender = 1;
    for (int t = 0; t < steps; ++t) {
      if (t > 0) {
        a = 0.9 * a + 0.5 * Eigen::Vector2d(normal(rng), normal(rng));
        v += a * kDt;
        p += v * kDt;
      }
      Eigen::VectorXd m(4);
      m << p.x() + noise * normal(rng), p.y() + noise * normal(rng), v.x() + noise * normal(rng),
          v.y() + noise * normal(rng);
      s.steps.push_back(t);
      s.messages.push_back(m);
    }
    out.push_back(std::move(s));
  }
  return out;
}

TEST(DynamicsModelTest, VelocityAidOnNoisyMessagesDoesNotTurnIntoFalseAlarms) {
  // Sensor noise on the aiding velocities, and accelerations the one-step model does not
  // follow, make an aided track drift; the gate learns by how much from the baseline instead of
  // flagging the genuine messages between offsets.
  const double noise = 0.05;
  auto model = DynamicsModel::Fit(RampingFlights(1, 60, 200, noise),
                                  RampingFlights(1000, 60, 200, noise), SwarmMessageSchema(), {});
  ASSERT_TRUE(model.ok()) << model.status();
  std::mt19937_64 rng(5);
  std::bernoulli_distribution compromised(0.3);
  int false_alarms = 0, clean = 0, missed = 0, offsets = 0;
  for (const LinkSequence& truth : RampingFlights(70000, 100, 200, noise)) {
    LinkSequence s = truth;
    std::vector<bool> offset(s.messages.size(), false);
    for (size_t t = 1; t < s.messages.size(); ++t) {
      offset[t] = compromised(rng);
      if (offset[t]) s.messages[t](0) += 4.0;  // positions 4 m off, velocities genuine
    }
    const std::vector<bool> trusted = TrustedRun(**model, s);
    for (size_t t = 1; t < trusted.size(); ++t) {
      if (offset[t]) {
        ++offsets;
        missed += trusted[t] ? 1 : 0;
      } else {
        ++clean;
        false_alarms += trusted[t] ? 0 : 1;
      }
    }
  }
  // Measured: 1.4% missed and 3.7% false alarms, the same decisions as with velocity aid off;
  // with the aided tracks judged by the one-step gate instead (AidedScale 1), 12.5% false
  // alarms. The 3.7% are the ramps, which a one-step model (velocity as a random walk) does not
  // follow over the steps it predicts through; the simulator's realism switch costs less (1.2%
  // in closed loop, docs/evaluation.md).
  EXPECT_LT(static_cast<double>(missed) / offsets, 0.02) << missed << " of " << offsets;
  EXPECT_LT(static_cast<double>(false_alarms) / clean, 0.05) << false_alarms << " of " << clean;
}

TEST(DynamicsModelTest, TooSmallABaselineOrABadBudgetIsRefused) {
  EXPECT_EQ(DynamicsModel::Fit(Flights(1, 1, 5), {}, SwarmMessageSchema(), {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  DynamicsOptions options;
  options.false_alarm_budget = 0.6;
  EXPECT_EQ(DynamicsModel::Fit(Flights(1, 10, 100), {}, SwarmMessageSchema(), options)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

// The filter-level contract: the dynamics detector through AgentFilter.
Episode AsEpisode(const LinkSequence& a, const LinkSequence& b) {
  Episode e;
  for (size_t t = 0; t < a.messages.size(); ++t) {
    Frame f;
    f.step = a.steps[t];
    f.own = a.messages[t];
    f.own(0) += 2;  // the receiver flies 2 m beside sender 1
    f.senders = {1, 2};
    f.messages = {a.messages[t], b.messages[t]};
    e.push_back(f);
  }
  return e;
}

FilterSpec DynamicsSpec() {
  FilterSpec spec;
  spec.configuration = kDynamicsConfiguration;
  spec.schema = SwarmMessageSchema();
  spec.detector.kind = DetectorKind::kDynamics;
  spec.recovery = RecoveryMethod::kModel;
  spec.resync_after = 50;
  return spec;
}

std::vector<Episode> PairedEpisodes(uint64_t seed, int count) {
  std::vector<Episode> out;
  for (int i = 0; i < count; ++i) {
    LinkSequence a = Flight(seed + i, 200);
    LinkSequence b = a;
    for (auto& m : b.messages) m(1) += 2;
    out.push_back(AsEpisode(a, b));
  }
  return out;
}

TEST(DynamicsFilterTest, AFirstMessageFarFromTheSwarmIsRecoveredWhereTheFormationPutsItsSender) {
  auto model = FilterModel::Fit(PairedEpisodes(1, 20), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  AgentFilter filter(*model);
  Frame first = PairedEpisodes(500, 1)[0][0];
  const Eigen::VectorXd genuine = first.messages[1];
  first.messages[1](0) += 80;  // a random value 80 m away
  auto v = filter.Filter(first);
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_TRUE(v->messages[0].trusted);
  EXPECT_FALSE(v->messages[1].trusted);
  EXPECT_FALSE(v->messages[1].withheld);
  EXPECT_TRUE(v->messages[1].recovered);
  ASSERT_EQ(v->messages[1].output.size(), 4);
  // Sender 2 flies 2 m beside sender 1 and 2.8 m from the receiver: its slot, not the lie.
  EXPECT_LT((v->messages[1].output.head(2) - genuine.head(2)).norm(), 0.5);
  EXPECT_LT((v->messages[1].output.tail(2) - genuine.tail(2)).norm(), 0.5);
  EXPECT_GE(v->messages[1].trust, 0);
  EXPECT_LT(v->messages[1].trust, 0.5);
}

TEST(DynamicsFilterTest, AFirstMessageFarFromAHoveringReceiverIsWithheldNotPassedOn) {
  auto model = FilterModel::Fit(PairedEpisodes(1, 20), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  AgentFilter filter(*model);
  Frame first = PairedEpisodes(500, 1)[0][0];
  first.own.tail(2).setZero();  // no heading: the formation cannot say where the sender is
  first.messages[1](0) += 80;
  auto v = filter.Filter(first);
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_FALSE(v->messages[1].trusted);
  EXPECT_TRUE(v->messages[1].withheld);
  EXPECT_FALSE(v->messages[1].recovered);
  EXPECT_EQ(v->messages[1].output.size(), 0);
}

// Sender 2 keeps a place of its own in each flight, anywhere in a square of side 2 x `half_side`
// around 2 m beside sender 1.
std::vector<Episode> LooseEpisodes(uint64_t seed, int count, double half_side) {
  std::vector<Episode> out;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> place(-half_side, half_side);
  for (int i = 0; i < count; ++i) {
    LinkSequence a = Flight(seed + i, 200);
    LinkSequence b = a;
    const double dx = place(rng), dy = 2 + place(rng);
    for (auto& m : b.messages) m(0) += dx, m(1) += dy;
    out.push_back(AsEpisode(a, b));
  }
  return out;
}

TEST(DynamicsFilterTest, GenuineMessagesAfterAReplayedBurstAreTrustedAgainSoon) {
  // Places within 0.5 m: the genuine messages after the burst and the track are both where the
  // formation expects the sender, so the formation cannot say which is wrong; the replayed
  // messages, 20 steps behind, are not.
  auto model = FilterModel::Fit(LooseEpisodes(1, 30, 0.5), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  int flagged_after = 0, after = 0, replays_flagged = 0, replays = 0;
  for (uint64_t flight = 0; flight < 6; ++flight) {
    Episode e = LooseEpisodes(800 + flight, 1, 0.5)[0];
    const Episode genuine = e;
    // Sender 2 replays its own messages of 20 steps before for 7 steps: each follows from the
    // one before, and their velocities are near enough the current ones to aid the track.
    for (int t = 60; t < 67; ++t) e[t].messages[1] = genuine[t - 20].messages[1];
    AgentFilter filter(*model);
    for (const Frame& f : e) {
      auto v = filter.Filter(f);
      ASSERT_TRUE(v.ok()) << v.status();
      if (f.step >= 60 && f.step < 67) {
        ++replays;
        replays_flagged += v->messages[1].trusted ? 0 : 1;
      } else if (f.step >= 67 && f.step < 120) {
        ++after;
        flagged_after += v->messages[1].trusted ? 0 : 1;
      }
    }
  }
  EXPECT_GE(replays_flagged, replays - 6) << replays_flagged << " of " << replays;
  // The genuine messages after it follow from the last trusted state, which no replayed
  // message moved: a few steps of the chain, and the track is back on them.
  EXPECT_LE(flagged_after, 6 * 5) << flagged_after << " of " << after;
}

TEST(DynamicsFilterTest, HugeFiniteValuesGiveTrustZeroAndLeaveTheHonestSenderAlone) {
  auto model = FilterModel::Fit(PairedEpisodes(1, 20), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  AgentFilter filter(*model);
  Episode e = PairedEpisodes(600, 1)[0];
  for (int t = 0; t < 20; ++t) ASSERT_TRUE(filter.Filter(e[t]).ok());
  Frame bad = e[20];
  bad.messages[1] << 1e308, -1e308, 1e308, -1e308;
  auto v = filter.Score(bad);
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_TRUE(v->messages[0].trusted);
  EXPECT_FALSE(v->messages[1].trusted);
  EXPECT_EQ(v->messages[1].trust, 0.0);
  EXPECT_TRUE(std::isfinite(v->messages[0].trust));
}

TEST(DynamicsFilterTest, SerialisedModelsDecideBitForBit) {
  auto model = FilterModel::Fit(PairedEpisodes(1, 20), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  auto copy = FilterModel::FromBytes((*model)->ToBytes());
  ASSERT_TRUE(copy.ok()) << copy.status();
  ASSERT_NE((*copy)->dynamics(), nullptr);
  EXPECT_EQ((*copy)->threshold(), (*model)->threshold());
  AgentFilter a(*model), b(*copy);
  const Episode episode = PairedEpisodes(700, 1)[0];
  for (const Frame& f : episode) {
    auto va = a.Filter(f);
    auto vb = b.Filter(f);
    ASSERT_TRUE(va.ok() && vb.ok());
    for (int k = 0; k < 2; ++k) {
      EXPECT_EQ(va->messages[k].score, vb->messages[k].score);
      EXPECT_EQ(va->messages[k].output, vb->messages[k].output);
    }
  }
  std::string bytes = (*model)->ToBytes();
  bytes[bytes.size() / 2] ^= 0x40;
  EXPECT_FALSE(FilterModel::FromBytes(bytes).ok());
}

// A library spec that leaves resync_after to the family re-acquires as the service's default
// does, not as the feature detectors re-synchronise.
TEST(DynamicsFilterTest, AnUnsetResyncAfterIsTheDynamicsFamilysDefault) {
  FilterSpec spec = DynamicsSpec();
  spec.resync_after = FilterSpec().resync_after;
  auto model = FilterModel::Fit(PairedEpisodes(1, 20), spec);
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->spec().resync_after, defaults::kDynamicsResyncAfter);
  EXPECT_EQ((*model)->dynamics()->options().resync_after, defaults::kDynamicsResyncAfter);
}

TEST(DynamicsFilterTest, CalibrationEpisodesSetTheThresholdAndTheRestIsFitted) {
  const std::vector<Episode> baseline = PairedEpisodes(1, 20);
  auto held_out = FilterModel::Fit(baseline, DynamicsSpec());
  auto calibrated = FilterModel::Fit(baseline, DynamicsSpec(), PairedEpisodes(3000, 10));
  ASSERT_TRUE(held_out.ok() && calibrated.ok());
  // Held out: 4 of 20 episodes set the threshold; with calibration episodes, all 20 are fitted.
  EXPECT_EQ((*held_out)->calibration_vectors(), 4 * 199 * 2);
  EXPECT_EQ((*calibrated)->calibration_vectors(), 10 * 199 * 2);
  EXPECT_GT((*calibrated)->fit_vectors(), (*held_out)->fit_vectors());
}


// A swarm of five senders beside the receiver, each flying its own wandering path, all with
// sensor noise `noise` on every component (`loud`: one sender's noise instead is `loud_noise`).
Episode NoisySwarm(uint64_t seed, double noise, int loud = -1, double loud_noise = 0) {
  std::vector<LinkSequence> links;
  for (int k = 0; k <= 5; ++k) {
    const double n = k == loud ? loud_noise : noise;
    links.push_back(Flight(seed * 10 + k, 200, 0.1, n, n, k));
  }
  Episode e;
  for (size_t t = 0; t < links[0].messages.size(); ++t) {
    Frame f;
    f.step = links[0].steps[t];
    f.own = links[0].messages[t];
    for (int k = 1; k <= 5; ++k) {
      f.senders.push_back(k);
      f.messages.push_back(links[k].messages[t]);
    }
    e.push_back(f);
  }
  return e;
}

std::vector<Episode> NoisySwarms(uint64_t first_seed, int count, double noise) {
  std::vector<Episode> out;
  for (int i = 0; i < count; ++i) out.push_back(NoisySwarm(first_seed + i, noise));
  return out;
}

struct FlightCounts {
  // Of the steps in [settle, until).
  int flagged = 0, total = 0;
  int flagged_of[6] = {};      // by sender
  double largest_scale = 1;
  int steps = 0, widened = 0;  // steps counted, and those with a condition scale above 1
};

FlightCounts FilterFlights(const std::shared_ptr<const FilterModel>& model,
                           const std::vector<Episode>& flights, int settle,
                           int until = std::numeric_limits<int>::max()) {
  FlightCounts c;
  for (const Episode& e : flights) {
    AgentFilter filter(model);
    for (const Frame& f : e) {
      auto v = filter.Filter(f);
      EXPECT_TRUE(v.ok()) << v.status();
      if (!v.ok()) return c;
      if (f.step < settle || f.step >= until) continue;
      c.largest_scale = std::max(c.largest_scale, v->condition_scale);
      ++c.steps;
      c.widened += v->condition_scale > 1 ? 1 : 0;
      for (const MessageVerdict& m : v->messages) {
        ++c.total;
        c.flagged += m.trusted ? 0 : 1;
        c.flagged_of[m.sender] += m.trusted ? 0 : 1;
      }
    }
  }
  return c;
}

TEST(DynamicsConditionsTest, NoisierSensorsOnEveryLinkWidenTheGateBackToTheBudget) {
  auto model = FilterModel::Fit(NoisySwarms(1, 30, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  FilterSpec fixed_spec = DynamicsSpec();
  fixed_spec.detector.max_condition_scale = 1;  // no adaptation
  auto fixed = FilterModel::Fit(NoisySwarms(1, 30, 0.02), fixed_spec);
  ASSERT_TRUE(fixed.ok()) << fixed.status();
  const std::vector<Episode> clean = NoisySwarms(9000, 5, 0.02);
  const std::vector<Episode> noisy = NoisySwarms(9100, 5, 0.06);  // the sensors got 3x noisier
  const FlightCounts at_baseline = FilterFlights(*model, clean, 0);
  EXPECT_LT(static_cast<double>(at_baseline.flagged) / at_baseline.total, 0.02);
  const FlightCounts adapted = FilterFlights(*model, noisy, 30);
  const FlightCounts late = FilterFlights(*model, noisy, 100);
  const FlightCounts not_adapted = FilterFlights(*fixed, noisy, 30);
  EXPECT_GT(static_cast<double>(not_adapted.flagged) / not_adapted.total, 0.15);
  EXPECT_LT(static_cast<double>(adapted.flagged) / adapted.total, 0.03)
      << adapted.flagged << " of " << adapted.total << ", scale up to " << adapted.largest_scale
      << "; without adaptation " << not_adapted.flagged << " of " << not_adapted.total
      << "; at baseline " << at_baseline.flagged << " of " << at_baseline.total;
  EXPECT_LT(static_cast<double>(late.flagged) / late.total, 0.02)
      << late.flagged << " of " << late.total;
  EXPECT_GT(adapted.largest_scale, 4);   // about 9: the residuals' variance grew ninefold
  EXPECT_LE(adapted.largest_scale, 25);  // the spec's bound
}

TEST(DynamicsConditionsTest, TheGateWidensWithinAFewStepsOfANoiseStep) {
  auto model = FilterModel::Fit(NoisySwarms(1, 30, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  // Flights whose sensors are 3x noisier from their first step: while the windows still hold
  // distances that the narrow gate of the first steps left out, those must count as soon as
  // the gate widens, or the scale climbs only as fast as the windows refill.
  const FlightCounts early = FilterFlights(*model, NoisySwarms(9400, 8, 0.06), 8, 40);
  // (Dropping the distances that arrive beyond the gate of the moment fails this.)
  EXPECT_LT(static_cast<double>(early.flagged) / early.total, 0.042)
      << early.flagged << " of " << early.total << ", scale up to " << early.largest_scale;
}

TEST(DynamicsConditionsTest, TheGateWidensFromAFlightsSecondStepUnderNoisierSensors) {
  // Forty baseline flights: enough first steps for the young windows' levels (100 in all).
  auto model = FilterModel::Fit(NoisySwarms(1, 40, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  // Steps 2 to 4 of flights 3x noisier from their first step: each window holds one to three
  // distances, too few for a ready level, and the young levels must widen the gate.
  const FlightCounts start = FilterFlights(*model, NoisySwarms(9500, 10, 0.06), 2, 5);
  EXPECT_GT(start.largest_scale, 2);
  // (Without the young levels about half of these are flagged.)
  EXPECT_LT(static_cast<double>(start.flagged) / start.total, 0.12)
      << start.flagged << " of " << start.total << ", scale up to " << start.largest_scale;
  // Step 1, when no window holds a distance yet: the frame's own distances give the scale.
  const FlightCounts second = FilterFlights(*model, NoisySwarms(9500, 10, 0.06), 1, 2);
  EXPECT_LT(static_cast<double>(second.flagged) / second.total, 0.12)
      << second.flagged << " of " << second.total;
  // In baseline conditions the same steps stay near the budget, widened at a few of them.
  const FlightCounts clean = FilterFlights(*model, NoisySwarms(9600, 10, 0.02), 1, 5);
  EXPECT_LT(static_cast<double>(clean.flagged) / clean.total, 0.05)
      << clean.flagged << " of " << clean.total;
  EXPECT_LT(clean.widened, 0.5 * clean.steps) << clean.widened << " of " << clean.steps;
  EXPECT_LT(clean.largest_scale, start.largest_scale);
}

// One sender whose first distances fall beyond the cap (a compromise, or a packet lost at the
// first steps) holds fewer distances than the others: it must not lift their young levels.
TEST(DynamicsConditionsTest, AYoungWindowWithFewerDistancesWidensTheGateForNobody) {
  auto model = FilterModel::Fit(NoisySwarms(1, 40, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  int widened = 0, steps = 0;
  for (int i = 0; i < 10; ++i) {
    Episode e = NoisySwarm(9700 + i, 0.02);
    AgentFilter filter(*model);
    for (int t = 0; t < 5; ++t) {
      Frame f = e[t];
      if (t == 1 || t == 2) f.messages[2].head(2).array() += 50.0;  // sender 3, far off
      auto v = filter.Filter(f);
      ASSERT_TRUE(v.ok()) << v.status();
      if (t >= 3) {
        ++steps;
        widened += v->condition_scale > 1 ? 1 : 0;
      }
    }
  }
  // As in clean flight, where a young trigger at the 80th percentile widens about a fifth (2 of
  // these 20 steps; 9 when the fewest distances set the shift for all).
  EXPECT_LT(widened, 0.3 * steps) << widened << " of " << steps;
}

TEST(DynamicsConditionsTest, ALoudMinoritySenderWidensTheGateForNobody) {
  auto model = FilterModel::Fit(NoisySwarms(1, 30, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  // Sender 3 of 5 sends noise 10x the baseline's (a compromise, or a broken sensor); two of
  // five could not move the lower median either.
  std::vector<Episode> flights;
  for (int i = 0; i < 5; ++i) flights.push_back(NoisySwarm(9200 + i, 0.02, 3, 0.2));
  const FlightCounts c = FilterFlights(*model, flights, 0);
  // The trigger is the 99.5th percentile of the statistic on clean flights: in baseline
  // conditions it widens at about that share of the steps, and the loud sender adds none.
  EXPECT_LT(c.widened, 0.02 * c.steps) << c.widened << " of " << c.steps;
  // It stays flagged: its own loudness does not widen its own gate.
  EXPECT_GT(c.flagged_of[3], 0.5 * 5 * 199);
}

TEST(DynamicsFilterTest, SerialisedYoungConditionLevelsDecideBitForBit) {
  // Forty flights: enough first steps for young levels, which a 3x noisier start then uses.
  auto model = FilterModel::Fit(NoisySwarms(1, 40, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  auto copy = FilterModel::FromBytes((*model)->ToBytes());
  ASSERT_TRUE(copy.ok()) << copy.status();
  AgentFilter a(*model), b(*copy);
  const Episode e = NoisySwarm(9800, 0.06);
  double largest = 1;
  for (int t = 0; t < 5; ++t) {
    auto va = a.Filter(e[t]);
    auto vb = b.Filter(e[t]);
    ASSERT_TRUE(va.ok() && vb.ok());
    EXPECT_EQ(va->condition_scale, vb->condition_scale) << "step " << t;
    largest = std::max(largest, va->condition_scale);
    for (size_t k = 0; k < va->messages.size(); ++k) {
      EXPECT_EQ(va->messages[k].score, vb->messages[k].score);
    }
  }
  EXPECT_GT(largest, 2);  // the young levels were read
}

TEST(DynamicsFilterTest, AMissingMessageIsPredictedNotRefused) {
  auto model = FilterModel::Fit(NoisySwarms(1, 20, 0.02), DynamicsSpec());
  ASSERT_TRUE(model.ok()) << model.status();
  AgentFilter filter(*model);
  const Episode e = NoisySwarm(9300, 0.02);
  for (int t = 0; t < 50; ++t) ASSERT_TRUE(filter.Filter(e[t]).ok());
  // Sender 2 falls silent (its packets are lost) from step 50 on.
  for (int t = 50; t < 50 + kMaxAbsentSteps + 5; ++t) {
    Frame lossy = e[t];
    lossy.senders.erase(lossy.senders.begin() + 1);
    lossy.messages.erase(lossy.messages.begin() + 1);
    auto v = filter.Filter(lossy);
    ASSERT_TRUE(v.ok()) << v.status();
    ASSERT_EQ(v->messages.size(), 4u);
    if (t - 49 <= kMaxAbsentSteps) {
      ASSERT_EQ(v->absent.size(), 1u) << "step " << t;
      const MessageVerdict& a = v->absent[0];
      EXPECT_EQ(a.sender, 2);
      EXPECT_TRUE(a.missing && a.recovered && !a.trusted);
      ASSERT_EQ(a.output.size(), 4);
      if (t < 55) {
        EXPECT_LT((a.output.head(2) - e[t].messages[1].head(2)).norm(), 0.5);
      }
    } else {
      EXPECT_TRUE(v->absent.empty()) << "step " << t << ": a sender silent this long has left";
    }
  }
  // An empty frame (nothing heard) is a frame too.
  Frame silent;
  silent.step = 200;
  silent.own = e[199].own;
  EXPECT_TRUE(filter.Filter(silent).ok());
}

}  // namespace
}  // namespace tif
