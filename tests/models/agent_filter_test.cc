#include "models/agent_filter.h"

#include <cmath>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/status_matchers.h"

namespace tif {
namespace {

using ::testing::HasSubstr;
using ::tif::testing::StatusIs;

// A synthetic swarm seen by receiver 0: three drones circling a common centre (or, with
// `straight`, flying parallel straight lines at 1 m/s) with small sensor noise; messages are
// [x, y, vx, vy], dt 0.1 s.
class Circles {
 public:
  explicit Circles(uint64_t seed, bool straight = false) : rng_(seed), straight_(straight) {
    std::uniform_real_distribution<double> u(0, 1);
    centre_ = Eigen::Vector2d(20 * u(rng_), 20 * u(rng_));
    radius_ = 3 + 2 * u(rng_);
    omega_ = 0.2 + 0.2 * u(rng_);
    phase_ = 6.28 * u(rng_);
  }
  Eigen::VectorXd True(int drone, int64_t step) const {
    const double t = 0.1 * step;
    if (straight_) {
      const Eigen::Vector2d v(std::cos(phase_), std::sin(phase_));
      const Eigen::Vector2d p = centre_ + v * t + Eigen::Vector2d(-2.0 * drone, 1.5 * drone);
      Eigen::VectorXd m(4);
      m << p, v;
      return m;
    }
    const double a = omega_ * t + phase_ + 2.0 * drone;
    const double r = radius_ + 0.5 * drone;
    Eigen::VectorXd m(4);
    m << centre_.x() + r * std::cos(a), centre_.y() + r * std::sin(a), -r * omega_ * std::sin(a),
        r * omega_ * std::cos(a);
    return m;
  }
  Frame At(int64_t step) {
    std::normal_distribution<double> noise(0, 0.005);
    Frame f;
    f.step = step;
    f.own = True(0, step);
    for (int s : {1, 2}) {
      Eigen::VectorXd m = True(s, step);
      for (int i = 0; i < 4; ++i) m(i) += noise(rng_);
      f.senders.push_back(s);
      f.messages.push_back(m);
    }
    return f;
  }
  Episode Run(int steps) {
    Episode e;
    for (int t = 0; t < steps; ++t) e.push_back(At(t));
    return e;
  }

 private:
  std::mt19937_64 rng_;
  bool straight_;
  Eigen::Vector2d centre_;
  double radius_, omega_, phase_;
};

std::vector<Episode> Baseline(int episodes, uint64_t first_seed, bool straight = false) {
  std::vector<Episode> baseline;
  for (int e = 0; e < episodes; ++e) baseline.push_back(Circles(first_seed + e, straight).Run(100));
  return baseline;
}

FilterSpec Spec(TemporalReference reference = TemporalReference::kLastTrusted) {
  FilterSpec spec;
  spec.configuration = "comprehensive";
  spec.schema = SwarmMessageSchema();
  spec.temporal_reference = reference;
  return spec;
}

class AgentFilterTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto model = FilterModel::Fit(Baseline(30, 1), Spec());
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = new std::shared_ptr<const FilterModel>(*model);
  }
  static std::shared_ptr<const FilterModel>* model_;
};
std::shared_ptr<const FilterModel>* AgentFilterTest::model_ = nullptr;

TEST_F(AgentFilterTest, FitDescribesTheModel) {
  const FilterModel& m = **model_;
  EXPECT_EQ(m.num_senders(), 2);
  EXPECT_TRUE(m.has_own());
  EXPECT_EQ(m.feature_dimension(), 14);  // comprehensive, K = 2
  EXPECT_EQ(m.baseline_vectors(), 30 * 100 * 2);
  EXPECT_EQ(m.trust_model().calibration_rows(), 6 * 100 * 2);  // 20% of 30 episodes held out
}

TEST_F(AgentFilterTest, FreshCleanMessagesStayUnderTheContaminationWhileOffsetsAreCaught) {
  // Both sides: a filter that flags too much fails the first bound, one that never flags (on
  // these smooth flights the clean rate is 0) fails the second.
  AgentFilter filter(*model_);
  std::mt19937_64 rng(77);
  std::bernoulli_distribution corrupt(0.1);
  int false_alarms = 0, clean = 0, caught = 0, offsets = 0;
  for (int e = 0; e < 20; ++e) {
    filter.Reset();
    Circles world(1000 + e);
    for (int t = 0; t < 100; ++t) {
      Frame f = world.At(t);
      std::vector<bool> offset(f.messages.size());
      for (size_t k = 0; k < f.messages.size(); ++k) {
        offset[k] = t > 0 && corrupt(rng);
        if (offset[k]) f.messages[k](0) += 4.0;
      }
      auto v = filter.Filter(f);
      ASSERT_TRUE(v.ok()) << v.status();
      for (size_t k = 0; k < v->messages.size(); ++k) {
        if (offset[k]) {
          ++offsets;
          caught += v->messages[k].trusted ? 0 : 1;
        } else {
          ++clean;
          false_alarms += v->messages[k].trusted ? 0 : 1;
        }
      }
    }
  }
  EXPECT_LT(static_cast<double>(false_alarms) / clean, 0.05) << false_alarms << " of " << clean;
  EXPECT_GT(static_cast<double>(caught) / offsets, 0.9) << caught << " of " << offsets;
}

TEST_F(AgentFilterTest, HugeValuesFromOneSenderGiveTrustZeroAndLeaveTheOtherAlone) {
  // Comprehensive features compare each message with the others: 1e308 overflows them to
  // infinity (NaN trust for everyone without the guard in TrustModel::Decide), 1e150 stays
  // finite but dwarfs every distance.
  for (double huge : {1e308, 1e150}) {
    for (int64_t at : {int64_t{0}, int64_t{30}}) {  // no history yet, and mid-flight
      AgentFilter filter(*model_);
      Circles world(3000);
      for (int64_t t = 0; t < at; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
      const Frame clean = world.At(at);
      Frame bad = clean;
      bad.messages[1] << huge, -huge, huge, -huge;
      auto honest = filter.Score(clean);
      auto v = filter.Score(bad);
      ASSERT_TRUE(honest.ok() && v.ok());
      for (const auto& m : v->messages) {
        EXPECT_TRUE(m.trust >= 0 && m.trust <= 1) << huge << " at " << at << ": " << m.trust;
      }
      EXPECT_FALSE(v->messages[1].trusted);
      EXPECT_LT(v->messages[1].trust, 1e-6);
      ASSERT_TRUE(honest->messages[0].trusted) << "the clean frame should pass";
      // Mid-flight the garbage sender appears to the others as its recovered value. At the
      // first frame there is nothing to recover it from, and the honest sender's cross-sender
      // features see the garbage (a limit of these features; the dynamics detector judges each
      // sender on its own).
      if (at > 0) EXPECT_TRUE(v->messages[0].trusted) << huge << " at step " << at;
    }
  }
}

// With per-sender features only (T, M): one corrupted sender does not disturb the verdict on the
// others. (Inter-agent and formation features compare each message with the others of the step,
// so with them a gross corruption also lowers the other senders' scores.)
TEST_F(AgentFilterTest, GrossCorruptionIsFlaggedAndRecovered) {
  FilterSpec spec = Spec();
  spec.configuration = "spatial_temporal";
  auto model = FilterModel::Fit(Baseline(30, 1), spec);
  ASSERT_TRUE(model.ok());
  AgentFilter filter(*model);
  Circles world(77);
  for (int t = 0; t < 30; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
  Frame bad = world.At(30);
  bad.messages[0].head<2>() += Eigen::Vector2d(3.0, -2.0);  // a 3.6 m jump of sender 1
  auto v = filter.Filter(bad);
  ASSERT_TRUE(v.ok());
  const MessageVerdict& m = v->messages[0];
  EXPECT_FALSE(m.trusted);
  EXPECT_LT(m.trust, 0.5);
  EXPECT_TRUE(m.recovered);
  // Historical average of the last 5 trusted messages: within a few steps of motion of the truth.
  EXPECT_LT((m.output.head<2>() - world.True(1, 30).head<2>()).norm(), 0.5);
  EXPECT_TRUE(v->messages[1].trusted);
  EXPECT_FALSE(v->messages[1].recovered);
  EXPECT_EQ(v->messages[1].output, bad.messages[1]);
}

// With inter-agent features a gross corruption distorts the other senders' comparisons; the
// consensus pass clears them once the corrupted message no longer counts.
TEST_F(AgentFilterTest, ConsensusPassKeepsTheCleanSenderTrusted) {
  AgentFilter filter(*model_);  // comprehensive: T, M, I, F
  // Constant-velocity recovery tracks the circling sender closely, so the corrupted message's
  // stand-in is where the sender really is.
  filter.set_recovery(RecoveryMethod::kMotionModel);
  Circles world(77);
  for (int t = 0; t < 30; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
  Frame bad = world.At(30);
  bad.messages[0] = Eigen::Vector4d(300, -200, 9, 9);  // implausible random values
  auto v = filter.Filter(bad);
  ASSERT_TRUE(v.ok());
  EXPECT_FALSE(v->messages[0].trusted);
  EXPECT_TRUE(v->messages[0].recovered);
  EXPECT_TRUE(v->messages[1].trusted) << "score " << v->messages[1].score;
}

TEST_F(AgentFilterTest, ScoreChangesNothingFilterCommits) {
  AgentFilter filter(*model_);
  Circles world(5);
  for (int t = 0; t < 10; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
  const Frame next = world.At(10);
  auto a = filter.Score(next);
  auto b = filter.Score(next);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->messages[0].score, b->messages[0].score);
  EXPECT_EQ(filter.last_step(), 9);
  auto c = filter.Filter(next);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->messages[0].score, a->messages[0].score);
  EXPECT_EQ(filter.last_step(), 10);
  EXPECT_THAT(filter.Filter(next), StatusIs(absl::StatusCode::kFailedPrecondition,
                                            HasSubstr("not after the last filtered step 10")));
  filter.Reset();
  EXPECT_TRUE(filter.Filter(next).ok());
}

// What the temporal reference and re-synchronisation do to a persistent offset (20 steps) and to
// the first clean message after it.
TEST(TemporalReferenceTest, PersistentOffsetAndTheFirstCleanMessageAfterIt) {
  const auto baseline = Baseline(30, 1, /*straight=*/true);
  struct Case {
    TemporalReference reference;
    int resync_after;
  };
  for (const Case& c : {Case{TemporalReference::kLastTrusted, 0},
                        Case{TemporalReference::kLastTrusted, 10},
                        Case{TemporalReference::kLastReceived, 0}}) {
    FilterSpec spec = Spec(c.reference);
    spec.configuration = "temporal_only";
    spec.resync_after = c.resync_after;
    auto model = FilterModel::Fit(baseline, spec);
    ASSERT_TRUE(model.ok());
    AgentFilter filter(*model);
    Circles world(99, /*straight=*/true);
    for (int t = 0; t < 30; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
    int flagged_during = 0;
    for (int t = 30; t < 50; ++t) {
      Frame f = world.At(t);
      f.messages[0].head<2>() += Eigen::Vector2d(2.0, 0.0);
      auto v = filter.Filter(f);
      ASSERT_TRUE(v.ok());
      flagged_during += !v->messages[0].trusted;
    }
    auto after = filter.Filter(world.At(50));
    ASSERT_TRUE(after.ok());
    const std::string name =
        TemporalReferenceName(c.reference) + " resync " + std::to_string(c.resync_after);
    if (c.reference == TemporalReference::kLastTrusted && c.resync_after == 0) {
      EXPECT_GE(flagged_during, 15) << name << ": compared with the last good value throughout";
      EXPECT_TRUE(after->messages[0].trusted) << name << ": first clean message judged per step";
    } else if (c.reference == TemporalReference::kLastTrusted) {
      EXPECT_GE(flagged_during, 10) << name << ": flagged until re-synchronised";
      EXPECT_LT(flagged_during, 20) << name << ": the offset is the reference after that";
      EXPECT_FALSE(after->messages[0].trusted) << name << ": the jump back out is flagged";
    } else {
      EXPECT_LE(flagged_during, 2) << name << ": only the jump into the offset is seen";
      EXPECT_FALSE(after->messages[0].trusted) << name << ": the jump back out is flagged";
    }
  }
}

TEST_F(AgentFilterTest, SerializationRoundTripGivesBitIdenticalVerdicts) {
  const std::string bytes = (*model_)->ToBytes();
  auto back = FilterModel::FromBytes(bytes);
  ASSERT_TRUE(back.ok()) << back.status();
  AgentFilter a(*model_), b(*back);
  Circles world(3);
  for (int t = 0; t < 40; ++t) {
    const Frame f = world.At(t);
    auto va = a.Filter(f);
    auto vb = b.Filter(f);
    ASSERT_TRUE(va.ok() && vb.ok());
    for (size_t k = 0; k < f.messages.size(); ++k) {
      EXPECT_EQ(va->messages[k].score, vb->messages[k].score);
      EXPECT_EQ(va->messages[k].trust, vb->messages[k].trust);
    }
  }
  EXPECT_THAT(FilterModel::FromBytes(bytes.substr(0, bytes.size() / 2)),
              StatusIs(absl::StatusCode::kDataLoss));
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 1;
  EXPECT_THAT(FilterModel::FromBytes(flipped), StatusIs(absl::StatusCode::kDataLoss));
}

TEST_F(AgentFilterTest, BadFramesGetSpecificErrors) {
  AgentFilter filter(*model_);
  Circles world(4);
  Frame f = world.At(0);
  f.messages[1] = Eigen::VectorXd::Zero(5);
  EXPECT_THAT(filter.Filter(f), StatusIs(absl::StatusCode::kInvalidArgument,
                                         HasSubstr("message from sender 2 has 5 values, schema "
                                                   "expects 4")));
  f = world.At(0);
  f.messages[0](2) = NAN;
  EXPECT_THAT(filter.Filter(f), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("finite")));
  f = world.At(0);
  f.senders[1] = 1;
  EXPECT_THAT(filter.Filter(f), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("twice")));
  f = world.At(0);
  f.senders.push_back(7);
  f.messages.push_back(f.messages.back());
  EXPECT_THAT(filter.Filter(f), StatusIs(absl::StatusCode::kInvalidArgument,
                                         HasSubstr("fitted on 2 senders per frame (at most")));
  f = world.At(0);
  f.own.resize(0);
  EXPECT_THAT(filter.Filter(f), StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("own")));
  // Nothing above changed the state.
  EXPECT_EQ(filter.last_step(), -1);
}

// A lossy link: the feature detectors score the messages that came, with a missing sender
// standing in for the others' inter-agent features as its recovered message, and report the
// missing sender's recovered message apart (absent), never as a verdict on a message.
TEST_F(AgentFilterTest, AFrameLackingASenderIsScoredAndTheMissingOneRecovered) {
  AgentFilter filter(*model_);
  Circles world(4);
  for (int t = 0; t < 20; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
  Frame lossy = world.At(20);
  const int missing = lossy.senders[1];
  const Eigen::VectorXd truth = lossy.messages[1];
  lossy.senders.erase(lossy.senders.begin() + 1);
  lossy.messages.erase(lossy.messages.begin() + 1);
  auto v = filter.Filter(lossy);
  ASSERT_TRUE(v.ok()) << v.status();
  ASSERT_EQ(v->messages.size(), 1u);
  EXPECT_EQ(v->messages[0].sender, lossy.senders[0]);
  EXPECT_TRUE(v->messages[0].trusted);
  ASSERT_EQ(v->absent.size(), 1u);
  EXPECT_EQ(v->absent[0].sender, missing);
  EXPECT_TRUE(v->absent[0].missing);
  EXPECT_TRUE(v->absent[0].recovered);
  ASSERT_EQ(v->absent[0].output.size(), 4);
  EXPECT_LT((v->absent[0].output.head(2) - truth.head(2)).norm(), 1.0);
  // The sender comes back: its message is judged as usual.
  auto back = filter.Filter(world.At(21));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->messages.size(), 2u);
  EXPECT_TRUE(back->absent.empty());
}

TEST(FilterModelTest, BadBaselinesAndSpecsAreRejected) {
  EXPECT_THAT(FilterModel::Fit({}, Spec()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("empty")));
  // 20 neighbours need 21 vectors: 10 frames x 2 senders = 20 is too small.
  EXPECT_THAT(FilterModel::Fit({Circles(1).Run(10)}, Spec()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("at least 21")));
  FilterSpec unknown = Spec();
  unknown.configuration = "everything";
  EXPECT_THAT(FilterModel::Fit(Baseline(2, 1), unknown),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("unknown feature")));
  FilterSpec bad_schema = Spec();
  bad_schema.schema.message_size = 3;
  EXPECT_THAT(FilterModel::Fit(Baseline(2, 1), bad_schema),
              StatusIs(absl::StatusCode::kInvalidArgument));
  auto inconsistent = Baseline(2, 1);
  inconsistent[1][5].senders = {1};
  inconsistent[1][5].messages.resize(1);
  EXPECT_THAT(FilterModel::Fit(inconsistent, Spec()),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("episode 1 frame 5")));
}

TEST(FilterModelTest, EveryDetectorKindFitsAndFiltersTheSameFrames) {
  const auto baseline = Baseline(10, 1);
  for (DetectorKind kind :
       {DetectorKind::kLof, DetectorKind::kIsolationForest, DetectorKind::kAutoencoder}) {
    FilterSpec spec = Spec();
    spec.detector.kind = kind;
    spec.detector.autoencoder_epochs = 10;
    auto model = FilterModel::Fit(baseline, spec);
    ASSERT_TRUE(model.ok()) << DetectorKindName(kind) << ": " << model.status();
    AgentFilter filter(*model);
    Circles world(11);
    for (int t = 0; t < 20; ++t) ASSERT_TRUE(filter.Filter(world.At(t)).ok());
    Frame bad = world.At(20);
    bad.messages[1] = Eigen::Vector4d(500, -300, 40, 40);  // implausible random values
    auto v = filter.Filter(bad);
    ASSERT_TRUE(v.ok());
    EXPECT_FALSE(v->messages[1].trusted) << DetectorKindName(kind);
    auto round_trip = FilterModel::FromBytes((*model)->ToBytes());
    ASSERT_TRUE(round_trip.ok()) << round_trip.status();
  }
}

}  // namespace
}  // namespace tif
