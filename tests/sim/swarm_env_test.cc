#include "sim/swarm_env.h"

#include <cmath>
#include <numbers>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "sim/controller.h"
#include "tests/testing/status_matchers.h"

namespace tif::sim {
namespace {

using ::tif::testing::StatusIs;

std::vector<Eigen::VectorXd> Actions(std::initializer_list<Eigen::Vector2d> v) {
  return std::vector<Eigen::VectorXd>(v.begin(), v.end());
}

// A point of the plane z = 0.
WorldVector W(double x, double y) { return WorldVector(x, y, 0.0); }

TEST(SwarmEnvTest, SameSeedSameEpisodeBitForBit) {
  SwarmConfig config;
  auto a = SwarmEnv::Create(config);
  auto b = SwarmEnv::Create(config);
  ASSERT_TRUE(a.ok() && b.ok());
  auto oa = (*a)->Reset(17);
  auto ob = (*b)->Reset(17);
  ASSERT_TRUE(oa.ok() && ob.ok());
  EXPECT_EQ(*oa, *ob);
  for (int t = 0; t < 50; ++t) {
    std::vector<Eigen::VectorXd> actions;
    for (int i = 0; i < 3; ++i) actions.push_back(Eigen::Vector2d(std::sin(t + i), std::cos(t)));
    auto sa = (*a)->Step(actions);
    auto sb = (*b)->Step(actions);
    ASSERT_TRUE(sa.ok() && sb.ok());
    EXPECT_EQ(sa->observations, sb->observations);
    EXPECT_EQ(sa->rewards, sb->rewards);
  }
  auto oc = (*a)->Reset(18);
  EXPECT_NE(*oc, *oa);
}

TEST(SwarmEnvTest, ResetRandomisesMissionAndRespectsStartSeparation) {
  SwarmConfig config;
  config.num_agents = 10;
  auto env = SwarmEnv::Create(config);
  ASSERT_TRUE(env.ok());
  std::vector<double> distances;
  for (uint64_t seed = 0; seed < 20; ++seed) {
    ASSERT_TRUE((*env)->Reset(seed).ok());
    const auto& p = (*env)->positions();
    for (int i = 0; i < 10; ++i)
      for (int j = i + 1; j < 10; ++j) EXPECT_GE((p[i] - p[j]).norm(), config.min_start_separation);
    const double d = ((*env)->endpoint() - (*env)->Reference()).norm();
    EXPECT_GE(d, config.endpoint_min_distance - 1e-9);
    EXPECT_LE(d, config.endpoint_max_distance + 1e-9);
    distances.push_back(d);
  }
  EXPECT_NE(distances.front(), distances.back());
}

TEST(SwarmEnvTest, EverySwarmSizeFromTwoToSixtyFourRuns) {
  for (int n : {2, 3, 5, 16, 33, 64}) {
    SwarmConfig config;
    config.num_agents = n;
    auto env = SwarmEnv::Create(config);
    ASSERT_TRUE(env.ok()) << n;
    auto obs = (*env)->Reset(1);
    ASSERT_TRUE(obs.ok()) << obs.status();
    ASSERT_EQ(static_cast<int>(obs->size()), n);
    EXPECT_EQ((*obs)[0].size(), 8 + 2 * (n - 1));
    EXPECT_EQ((*env)->State().size(), 6 * n + 3);
    auto step = (*env)->Step(std::vector<Eigen::VectorXd>(n, Eigen::Vector2d(0.1, 0)));
    ASSERT_TRUE(step.ok());
  }
  SwarmConfig bad;
  bad.num_agents = 65;
  EXPECT_THAT(SwarmEnv::Create(bad), StatusIs(absl::StatusCode::kInvalidArgument));
  bad.num_agents = 1;
  EXPECT_THAT(SwarmEnv::Create(bad), StatusIs(absl::StatusCode::kInvalidArgument));
}

class HandMadeStateTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_.num_agents = 2;
    auto env = SwarmEnv::Create(config_);
    ASSERT_TRUE(env.ok());
    env_ = *std::move(env);
    const double a = config_.wing_half_angle_deg * std::numbers::pi / 180;
    slot1_ = W(-2 * std::cos(a), 2 * std::sin(a));  // heading +x, ref at origin
  }
  SwarmConfig config_;
  std::unique_ptr<SwarmEnv> env_;
  WorldVector slot1_;
};

TEST_F(HandMadeStateTest, ObservationLayout) {
  auto obs =
      env_->SetStateForTest({W(1, 0), W(-3, 4)}, {W(0.5, -0.5), W(0, 0)}, W(0, 0), W(10, 0), 0);
  ASSERT_TRUE(obs.ok());
  const Eigen::VectorXd& o = (*obs)[0];
  ASSERT_EQ(o.size(), 10);
  EXPECT_EQ(o.segment<2>(0), Eigen::Vector2d(1, 0));       // own position
  EXPECT_EQ(o.segment<2>(2), Eigen::Vector2d(0.5, -0.5));  // own velocity
  EXPECT_EQ(o.segment<2>(4), Eigen::Vector2d(-1, 0));      // slot (origin) - p
  EXPECT_EQ(o.segment<2>(6), Eigen::Vector2d(9, 0));       // endpoint - p
  EXPECT_EQ(o.segment<2>(8), Eigen::Vector2d(-4, 4));      // peer 1 - p
  const Eigen::VectorXd& o1 = (*obs)[1];
  EXPECT_TRUE(o1.segment<2>(4).isApprox((slot1_ - W(-3, 4)).head<2>()));
  EXPECT_EQ(o1.segment<2>(8), Eigen::Vector2d(4, -4));
  // The global state: positions relative to the reference, velocities, slot errors, endpoint.
  const Eigen::VectorXd s = env_->State();
  EXPECT_EQ(s.segment<2>(0), Eigen::Vector2d(1, 0));
  EXPECT_EQ(s.segment<2>(2), Eigen::Vector2d(0.5, -0.5));
  EXPECT_EQ(s.segment<2>(12), Eigen::Vector2d(10, 0));
  EXPECT_EQ(s(14), 0.0);
}

TEST_F(HandMadeStateTest, EachRewardComponent) {
  // Drone 1 sits on its slot and flies at cruise speed, so it stays on it. Drone 0 is 1 m ahead of
  // its slot and flies back at full speed.
  ASSERT_TRUE(
      env_->SetStateForTest({W(1, 0), slot1_}, {W(0, 0), W(0, 0)}, W(0, 0), W(10, 0), 0).ok());
  auto step = env_->Step(Actions({{-2, 0}, {1, 0}}));
  ASSERT_TRUE(step.ok());
  const RewardTerms& t = step->infos[0].terms;
  // Slot 0 moved to (0.1, 0); drone 0 is at (0.8, 0): error 1.0 -> 0.7.
  EXPECT_NEAR(step->infos[0].formation_error, 0.7, 1e-12);
  EXPECT_NEAR(t.target, (1.0 - 0.7) / (2.0 * 0.1), 1e-12);
  EXPECT_NEAR(t.alignment, 1.0, 1e-12);  // full speed toward the slot, error > radius
  EXPECT_NEAR(t.cohesion, -0.7 / 2.0, 1e-12);
  EXPECT_EQ(t.collision, 0.0);
  EXPECT_NEAR(t.control, -1.0, 1e-12);
  const RewardWeights& w = config_.weights;
  EXPECT_NEAR(step->rewards[0],
              w.target * t.target + w.alignment * t.alignment + w.cohesion * t.cohesion +
                  w.collision * t.collision + w.control * t.control,
              1e-12);
  const RewardTerms& t1 = step->infos[1].terms;
  EXPECT_NEAR(step->infos[1].formation_error, 0.0, 1e-12);
  EXPECT_NEAR(t1.target, 0.0, 1e-12);
  EXPECT_EQ(t1.alignment, 0.0);
  EXPECT_NEAR(t1.control, -0.25, 1e-12);
}

TEST_F(HandMadeStateTest, AlignmentFadesNearTheSlotAndCollisionInsideSafetyDistance) {
  // Drone 0 ends 0.25 m behind its slot flying toward it at 1 m/s: alignment 0.5 * 0.25 / 0.5.
  ASSERT_TRUE(
      env_->SetStateForTest({W(-0.25, 0), W(-0.25, 0.5)}, {W(0, 0), W(0, 0)}, W(0, 0), W(10, 0), 0)
          .ok());
  auto step = env_->Step(Actions({{1, 0}, {0, 0}}));
  ASSERT_TRUE(step.ok());
  EXPECT_NEAR(step->infos[0].formation_error, 0.25, 1e-12);
  EXPECT_NEAR(step->infos[0].terms.alignment, 0.5 * 0.25 / 0.5, 1e-12);
  // The drones are 0.5154 m apart, inside the 1.0 m safety distance: both are penalised.
  const double d = (Eigen::Vector2d(-0.15, 0) - Eigen::Vector2d(-0.25, 0.5)).norm();
  EXPECT_NEAR(step->infos[0].terms.collision, -(1.0 - d / 1.0), 1e-12);
  EXPECT_NEAR(step->infos[1].terms.collision, -(1.0 - d / 1.0), 1e-12);
}

TEST_F(HandMadeStateTest, CommandsAreClippedToMaxSpeed) {
  ASSERT_TRUE(
      env_->SetStateForTest({W(0, 0), slot1_}, {W(0, 0), W(0, 0)}, W(0, 0), W(10, 0), 0).ok());
  auto step = env_->Step(Actions({{30, 40}, {0, 0}}));
  ASSERT_TRUE(step.ok());
  EXPECT_TRUE(env_->velocities()[0].isApprox(W(1.2, 1.6)));
  EXPECT_TRUE(env_->positions()[0].isApprox(W(0.12, 0.16)));
}

TEST_F(HandMadeStateTest, ReferenceStopsAtTheEndpoint) {
  ASSERT_TRUE(
      env_->SetStateForTest({W(0, 0), slot1_}, {W(0, 0), W(0, 0)}, W(0, 0), W(1, 0), 5).ok());
  EXPECT_TRUE(env_->Reference().isApprox(W(0.5, 0)));
  ASSERT_TRUE(
      env_->SetStateForTest({W(0, 0), slot1_}, {W(0, 0), W(0, 0)}, W(0, 0), W(1, 0), 50).ok());
  EXPECT_TRUE(env_->Reference().isApprox(W(1, 0)));
}

TEST(SwarmEnvTest, TruncatesAtMaxStepsAndRejectsBadActions) {
  SwarmConfig config;
  config.max_steps = 3;
  auto env = SwarmEnv::Create(config);
  ASSERT_TRUE(env.ok());
  EXPECT_THAT((*env)->Step(std::vector<Eigen::VectorXd>(3, Eigen::Vector2d::Zero())),
              StatusIs(absl::StatusCode::kFailedPrecondition));
  ASSERT_TRUE((*env)->Reset(1).ok());
  EXPECT_THAT((*env)->Step(std::vector<Eigen::VectorXd>(2, Eigen::Vector2d::Zero())),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("expected one")));
  EXPECT_THAT((*env)->Step(std::vector<Eigen::VectorXd>(3, Eigen::Vector3d::Zero())),
              StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT((*env)->Step(std::vector<Eigen::VectorXd>(3, Eigen::Vector2d(NAN, 0))),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("finite")));
  for (int t = 0; t < 3; ++t) {
    auto step = (*env)->Step(std::vector<Eigen::VectorXd>(3, Eigen::Vector2d::Zero()));
    ASSERT_TRUE(step.ok());
    EXPECT_EQ(step->truncations[0], t == 2);
    EXPECT_FALSE(step->terminations[0]);
  }
  EXPECT_THAT((*env)->Step(std::vector<Eigen::VectorXd>(3, Eigen::Vector2d::Zero())),
              StatusIs(absl::StatusCode::kFailedPrecondition));
}

// Peers are seen only through the channel: a frozen channel changes the peer block and nothing
// else, and labels the stale messages.
TEST(SwarmEnvTest, PeerBlockComesFromTheChannel) {
  SwarmConfig config;
  auto clean = SwarmEnv::Create(config);
  auto frozen = SwarmEnv::Create(config, std::make_unique<FrozenAtStartChannel>());
  ASSERT_TRUE((*clean)->Reset(5).ok());
  ASSERT_TRUE((*frozen)->Reset(5).ok());
  const std::vector<Eigen::VectorXd> actions(3, Eigen::Vector2d(1.0, 0.5));
  auto a = (*clean)->Step(actions);
  auto b = (*frozen)->Step(actions);
  ASSERT_TRUE(a.ok() && b.ok());
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(a->observations[i].head(8), b->observations[i].head(8));
    EXPECT_NE(a->observations[i].tail(4), b->observations[i].tail(4));
    for (int j = 0; j < 3; ++j) {
      EXPECT_EQ(b->infos[i].inbox.messages[j].compromised, i != j);
      EXPECT_FALSE(a->infos[i].inbox.messages[j].compromised);
    }
  }
}

class ZeroingFilter : public InboxFilter {
 public:
  absl::Status Filter(int, std::vector<Inbox>& inboxes) override {
    for (size_t i = 0; i < inboxes.size(); ++i) {
      for (size_t j = 0; j < inboxes[i].messages.size(); ++j) {
        if (j != i) inboxes[i].messages[j].payload.setZero();
      }
    }
    return absl::OkStatus();
  }
};

TEST(SwarmEnvTest, InboxFilterSitsBetweenChannelAndObservation) {
  SwarmConfig config;
  auto env = SwarmEnv::Create(config);
  ZeroingFilter filter;
  (*env)->set_inbox_filter(&filter);
  auto obs = (*env)->Reset(3);
  ASSERT_TRUE(obs.ok());
  // Peer positions read as the origin: relative position = -own position.
  EXPECT_TRUE((*obs)[0].segment<2>(8).isApprox(-(*env)->positions()[0].head<2>()));
}

}  // namespace
}  // namespace tif::sim

namespace tif::sim {
namespace {

class SpaceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_.num_agents = 2;
    config_.spatial_dims = 3;
    auto env = SwarmEnv::Create(config_);
    ASSERT_TRUE(env.ok()) << env.status();
    env_ = *std::move(env);
  }
  SwarmConfig config_;
  std::unique_ptr<SwarmEnv> env_;
};

TEST_F(SpaceTest, SizesFollowTheDimension) {
  EXPECT_EQ(env_->observation_size(), 12 + 3);
  EXPECT_EQ(env_->state_size(), 9 * 2 + 4);
  EXPECT_EQ(env_->action_size(), 3);
  EXPECT_EQ(env_->message_size(), 6);
  EXPECT_EQ(ObservationSize(10, 2), 8 + 2 * 9);  // the plane's layout is what it was
  EXPECT_EQ(StateSize(10, 2), 6 * 10 + 3);
}

TEST_F(SpaceTest, ObservationStateAndMessageLayout) {
  // Heading +x climbing 3 m over 4 m: the V is horizontal at the reference's altitude.
  auto obs = env_->SetStateForTest({{1, 0, 10}, {-3, 4, 12}}, {{0.5, -0.5, 0.25}, {0, 0, 0}},
                                   {0, 0, 10}, {4, 0, 13}, 0);
  ASSERT_TRUE(obs.ok()) << obs.status();
  const Eigen::VectorXd& o = (*obs)[0];
  ASSERT_EQ(o.size(), 15);
  EXPECT_EQ(o.segment<3>(0), Eigen::Vector3d(1, 0, 10));         // own position
  EXPECT_EQ(o.segment<3>(3), Eigen::Vector3d(0.5, -0.5, 0.25));  // own velocity
  EXPECT_EQ(o.segment<3>(6), Eigen::Vector3d(-1, 0, 0));         // slot (the start) - p
  EXPECT_EQ(o.segment<3>(9), Eigen::Vector3d(3, 0, 3));          // endpoint - p
  EXPECT_EQ(o.segment<3>(12), Eigen::Vector3d(-4, 4, 2));        // peer 1 - p
  // Drone 1's slot is on the left wing, at the leader's altitude.
  const double a = config_.wing_half_angle_deg * std::numbers::pi / 180;
  EXPECT_TRUE(env_->Slots()[1].isApprox(Eigen::Vector3d(-2 * std::cos(a), 2 * std::sin(a), 10)));
  const Eigen::VectorXd s = env_->State();
  EXPECT_EQ(s.segment<3>(0), Eigen::Vector3d(1, 0, 0));  // p_0 - ref
  EXPECT_EQ(s.segment<3>(3), Eigen::Vector3d(0.5, -0.5, 0.25));
  EXPECT_EQ(s.segment<3>(18), Eigen::Vector3d(4, 0, 3));  // E - ref
  EXPECT_EQ(s(21), 0.0);
  const Eigen::VectorXd& m = env_->last_infos()[1].inbox.messages[0].payload;
  ASSERT_EQ(m.size(), 6);
  EXPECT_EQ(m, (Eigen::VectorXd(6) << 1, 0, 10, 0.5, -0.5, 0.25).finished());
}

TEST_F(SpaceTest, TheReferenceClimbsAlongTheMissionAndVerticalCommandsMoveTheDrone) {
  ASSERT_TRUE(env_->SetStateForTest({{0, 0, 10}, {-2, 2, 10}}, {{0, 0, 0}, {0, 0, 0}}, {0, 0, 10},
                                    {4, 0, 13}, 10)
                  .ok());
  // 10 steps at 1 m/s: 1 m along the 5 m path, 0.6 m of it up.
  EXPECT_TRUE(env_->Reference().isApprox(Eigen::Vector3d(0.8, 0, 10.6)));
  auto step = env_->Step({Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, 30)});
  ASSERT_TRUE(step.ok()) << step.status();
  EXPECT_TRUE(env_->positions()[0].isApprox(Eigen::Vector3d(0, 0, 10.1)));
  EXPECT_TRUE(env_->velocities()[1].isApprox(Eigen::Vector3d(0, 0, 2)));  // clipped to max speed
  EXPECT_THAT(env_->Step({Eigen::Vector2d(0, 0), Eigen::Vector2d(0, 0)}),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("expected 3")));
}

TEST_F(SpaceTest, MissionsStartAndEndInTheAltitudeBandAndTheProportionalControllerFliesThem) {
  config_.num_agents = 5;
  auto env = SwarmEnv::Create(config_);
  ASSERT_TRUE(env.ok());
  std::vector<double> start_altitudes;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    auto obs = (*env)->Reset(seed);
    ASSERT_TRUE(obs.ok());
    const WorldVector ref = (*env)->Reference();
    start_altitudes.push_back(ref.z());
    EXPECT_GE(ref.z(), config_.min_altitude);
    EXPECT_LE(ref.z(), config_.max_altitude);
    EXPECT_GE((*env)->endpoint().z(), config_.min_altitude);
    EXPECT_LE((*env)->endpoint().z(), config_.max_altitude);
    for (const WorldVector& p : (*env)->positions()) {
      EXPECT_LE(std::abs(p.z() - ref.z()), config_.start_spread + 1e-12);
    }
    // Flying straight at the slot ends the mission within its lag (cruise / gain = 0.2 m).
    const ProportionalController controller(5.0, 3);
    StepResult step;
    for (int t = 0; t < config_.max_steps; ++t) {
      std::vector<Eigen::VectorXd> actions;
      for (int i = 0; i < 5; ++i) actions.push_back(controller.Act(i, (*obs)[i]));
      auto s = (*env)->Step(actions);
      ASSERT_TRUE(s.ok());
      *obs = s->observations;
      step = *std::move(s);
    }
    for (int i = 0; i < 5; ++i) EXPECT_LT(step.infos[i].formation_error, 0.3) << seed << " " << i;
    const auto slots = (*env)->Slots();
    for (int i = 1; i < 5; ++i) EXPECT_DOUBLE_EQ(slots[i].z(), slots[0].z());
  }
  EXPECT_NE(start_altitudes.front(), start_altitudes.back());
}

TEST_F(SpaceTest, SensorNoiseReachesEveryComponentOfTheMessage) {
  SwarmConfig config = Realistic(config_);
  auto env = SwarmEnv::Create(config);
  ASSERT_TRUE(env.ok());
  ASSERT_TRUE((*env)->Reset(4).ok());
  const Eigen::VectorXd& received = (*env)->last_infos()[1].inbox.messages[0].payload;
  Eigen::VectorXd truth(6);
  truth << (*env)->positions()[0], (*env)->velocities()[0];
  for (int c = 0; c < 6; ++c) EXPECT_NE(received(c), truth(c)) << c;
  EXPECT_LT((received - truth).cwiseAbs().maxCoeff(), 0.5);
}

TEST(SwarmEnvTest, BadDimensionsAndOffPlaneStatesAreRejected) {
  SwarmConfig config;
  config.spatial_dims = 4;
  EXPECT_THAT(SwarmEnv::Create(config),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("2 or 3")));
  config.spatial_dims = 3;
  config.min_altitude = 30;
  config.max_altitude = 20;
  EXPECT_THAT(SwarmEnv::Create(config),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("max_altitude")));
  SwarmConfig plane;
  plane.num_agents = 2;
  auto env = SwarmEnv::Create(plane);
  ASSERT_TRUE(env.ok());
  EXPECT_THAT((*env)->SetStateForTest({{0, 0, 1}, {1, 0, 0}}, {{0, 0, 0}, {0, 0, 0}}, {0, 0, 0},
                                      {1, 0, 0}, 0),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("z = 0")));
}

}  // namespace
}  // namespace tif::sim
