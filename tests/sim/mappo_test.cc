#include <cstring>
#include <filesystem>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/byte_io.h"
#include "sim/baseline_recorder.h"
#include "sim/evaluation.h"
#include "sim/mappo_policy.h"
#include "sim/mappo_trainer.h"
#include "tests/testing/status_matchers.h"

namespace tif::sim {
namespace {

using ::testing::HasSubstr;
using ::tif::testing::StatusIs;

MappoOptions SmallRun() {
  MappoOptions o;
  o.total_steps = 1'000'000;
  o.episodes_per_update = 5;
  o.epochs = 10;
  o.seed = 3;
  return o;
}

double MeanReturn(const MappoPolicy& policy, const SwarmConfig& config) {
  auto metrics = RunEpisodes(config, policy, {}, 8, 500);
  EXPECT_TRUE(metrics.ok());
  return Summarize("p", "clean", *metrics, config.num_agents).episode_return.mean;
}

TEST(MappoTrainerTest, ShortTrainingRunImprovesTheReturn) {
  SwarmConfig config;
  auto trainer = MappoTrainer::Create(config, SmallRun());
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  const double before = MeanReturn((*trainer)->Policy(), config);
  auto progress = (*trainer)->RunUpdates(30);
  ASSERT_TRUE(progress.ok()) << progress.status();
  const double after = MeanReturn((*trainer)->Policy(), config);
  EXPECT_GT(after, before + 50.0) << "before " << before << " after " << after;
  EXPECT_EQ(progress->steps, 30 * 5 * 200);
}

TEST(MappoTrainerTest, ResultDoesNotDependOnThreadCount) {
  SwarmConfig config;
  MappoOptions one = SmallRun();
  one.threads = 1;
  MappoOptions two = SmallRun();
  two.threads = 2;
  auto a = MappoTrainer::Create(config, one);
  auto b = MappoTrainer::Create(config, two);
  ASSERT_TRUE((*a)->RunUpdates(3).ok());
  ASSERT_TRUE((*b)->RunUpdates(3).ok());
  EXPECT_EQ((*a)->Policy().ToBytes(), (*b)->Policy().ToBytes());
}

TEST(MappoTrainerTest, RejectsBadOptions) {
  MappoOptions o;
  o.epochs = 0;
  EXPECT_THAT(MappoTrainer::Create(SwarmConfig{}, o), StatusIs(absl::StatusCode::kInvalidArgument));
  o = MappoOptions{};
  o.gamma = 1.5;
  EXPECT_THAT(MappoTrainer::Create(SwarmConfig{}, o), StatusIs(absl::StatusCode::kInvalidArgument));
}

class PolicyFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto trainer = MappoTrainer::Create(config_, SmallRun());
    ASSERT_TRUE(trainer.ok());
    ASSERT_TRUE((*trainer)->RunUpdates(2).ok());
    policy_ = std::make_unique<MappoPolicy>((*trainer)->Policy());
    bytes_ = policy_->ToBytes();
  }
  SwarmConfig config_;
  std::unique_ptr<MappoPolicy> policy_;
  std::string bytes_;
};

TEST_F(PolicyFileTest, SaveLoadRoundTripGivesIdenticalActions) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "tif_policy_roundtrip.tifp").string();
  TIF_ASSERT_OK(policy_->SaveFile(path));
  auto loaded = MappoPolicy::LoadFile(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  std::filesystem::remove(path);
  TIF_EXPECT_OK(loaded->CheckCompatible(config_));
  auto env = SwarmEnv::Create(config_);
  auto obs = (*env)->Reset(9);
  for (int t = 0; t < 20; ++t) {
    std::vector<Eigen::VectorXd> actions;
    for (int i = 0; i < 3; ++i) {
      const Eigen::VectorXd a = policy_->Act(i, (*obs)[i]);
      EXPECT_EQ(a, loaded->Act(i, (*obs)[i]));  // bit-identical
      actions.push_back(a);
    }
    auto step = (*env)->Step(actions);
    *obs = step->observations;
  }
}

TEST_F(PolicyFileTest, TruncatedFileIsDataLoss) {
  for (size_t cut : {size_t{0}, size_t{5}, bytes_.size() / 2, bytes_.size() - 1}) {
    EXPECT_THAT(MappoPolicy::FromBytes(bytes_.substr(0, cut)),
                StatusIs(absl::StatusCode::kDataLoss))
        << "cut at " << cut;
  }
}

TEST_F(PolicyFileTest, FlippedByteIsDataLoss) {
  std::string corrupt = bytes_;
  corrupt[corrupt.size() / 3] ^= 0x40;
  EXPECT_THAT(MappoPolicy::FromBytes(corrupt),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("checksum")));
}

TEST_F(PolicyFileTest, WrongVersionIsFailedPrecondition) {
  ASSERT_TRUE(OpenSealed(bytes_, "policy").ok());
  std::string body = bytes_.substr(0, bytes_.size() - 8);
  const uint32_t version = 99;
  std::memcpy(body.data() + 6, &version, 4);  // right after the 6-byte magic
  EXPECT_THAT(MappoPolicy::FromBytes(SealWithChecksum(body)),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("version 99")));
}

TEST_F(PolicyFileTest, WrongMagicIsInvalidArgument) {
  std::string body = bytes_.substr(0, bytes_.size() - 8);
  body[0] = 'X';
  EXPECT_THAT(MappoPolicy::FromBytes(SealWithChecksum(body)),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("magic")));
}

TEST_F(PolicyFileTest, WrongSwarmSizeIsInvalidArgument) {
  SwarmConfig four;
  four.num_agents = 4;
  EXPECT_THAT(policy_->CheckCompatible(four),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("3 drones")));
}

TEST_F(PolicyFileTest, FlyingAnotherSwarmIsRefusedBeforeAnyStep) {
  // The policy reads a 3-drone observation; a 4-drone swarm's is longer, a 3D one's laid out
  // otherwise. Recording or evaluating must refuse at once, not act on a truncated reading.
  SwarmConfig four;
  four.num_agents = 4;
  EXPECT_THAT(RecordBaseline(four, *policy_, {}, 1, 1),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("3 drones")));
  EXPECT_THAT(RunEpisodes(four, *policy_, {}, 1, 1),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("3 drones")));
  const SwarmConfig plane;  // 2D
  EXPECT_THAT(RecordBaseline(plane, ProportionalController(5.0, 3), {}, 1, 1),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("flies in 3D")));
}

TEST_F(PolicyFileTest, MissingFileIsNotFound) {
  EXPECT_THAT(MappoPolicy::LoadFile("/nonexistent/dir/policy.tifp"),
              StatusIs(absl::StatusCode::kNotFound));
}

}  // namespace
}  // namespace tif::sim

namespace tif::sim {
namespace {

// Parameter sharing in space: one actor and one critic for four drones in 3D.
SwarmConfig SharedSwarm() {
  SwarmConfig config;
  config.num_agents = 4;
  config.spatial_dims = 3;
  return config;
}

MappoOptions SharedRun(int threads) {
  MappoOptions o = SmallRun();
  o.share_parameters = true;
  o.threads = threads;
  return o;
}

TEST(SharedMappoTest, ResultDoesNotDependOnThreadCountAndRepeats) {
  auto a = MappoTrainer::Create(SharedSwarm(), SharedRun(1));
  auto b = MappoTrainer::Create(SharedSwarm(), SharedRun(2));
  auto c = MappoTrainer::Create(SharedSwarm(), SharedRun(2));
  ASSERT_TRUE(a.ok() && b.ok() && c.ok()) << a.status();
  ASSERT_TRUE((*a)->RunUpdates(2).ok());
  ASSERT_TRUE((*b)->RunUpdates(2).ok());
  ASSERT_TRUE((*c)->RunUpdates(2).ok());
  EXPECT_EQ((*a)->Policy().ToBytes(), (*b)->Policy().ToBytes());
  EXPECT_EQ((*b)->Policy().ToBytes(), (*c)->Policy().ToBytes());
}

TEST(SharedMappoTest, OneNetworkForEveryDroneThatKnowsWhichDroneItFlies) {
  auto trainer = MappoTrainer::Create(SharedSwarm(), SharedRun(2));
  ASSERT_TRUE(trainer.ok());
  ASSERT_TRUE((*trainer)->RunUpdates(3).ok());
  const MappoPolicy policy = (*trainer)->Policy();
  EXPECT_TRUE(policy.shared());
  EXPECT_EQ(policy.num_agents(), 4);
  EXPECT_EQ(policy.spatial_dims(), 3);
  EXPECT_EQ(&policy.actor(0), &policy.actor(3));
  EXPECT_EQ(policy.observation_size(), ObservationSize(4, 3));
  EXPECT_EQ(policy.actor(0).network.input_size(), ObservationSize(4, 3) + 4);
  // The same observation flown by two drones: the id makes the difference.
  auto env = SwarmEnv::Create(SharedSwarm());
  auto obs = (*env)->Reset(2);
  ASSERT_TRUE(obs.ok());
  const Eigen::VectorXd a0 = policy.Act(0, (*obs)[1]);
  const Eigen::VectorXd a1 = policy.Act(1, (*obs)[1]);
  ASSERT_EQ(a0.size(), 3);
  EXPECT_GT((a0 - a1).norm(), 1e-6);
}

TEST(SharedMappoTest, ShortTrainingInSpaceImprovesTheReturn) {
  auto trainer = MappoTrainer::Create(SharedSwarm(), SharedRun(2));
  ASSERT_TRUE(trainer.ok());
  const double before = MeanReturn((*trainer)->Policy(), SharedSwarm());
  ASSERT_TRUE((*trainer)->RunUpdates(20).ok());
  const double after = MeanReturn((*trainer)->Policy(), SharedSwarm());
  EXPECT_GT(after, before + 30.0) << "before " << before << " after " << after;
}

TEST(SharedMappoTest, FileRoundTripKeepsTheLayoutAndTheActions) {
  auto trainer = MappoTrainer::Create(SharedSwarm(), SharedRun(2));
  ASSERT_TRUE((*trainer)->RunUpdates(1).ok());
  const MappoPolicy policy = (*trainer)->Policy();
  auto loaded = MappoPolicy::FromBytes(policy.ToBytes());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_TRUE(loaded->shared());
  EXPECT_EQ(loaded->spatial_dims(), 3);
  TIF_EXPECT_OK(loaded->CheckCompatible(SharedSwarm()));
  SwarmConfig plane = SharedSwarm();
  plane.spatial_dims = 2;
  EXPECT_THAT(loaded->CheckCompatible(plane),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("3D")));
  auto env = SwarmEnv::Create(SharedSwarm());
  auto obs = (*env)->Reset(11);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(policy.Act(i, (*obs)[i]), loaded->Act(i, (*obs)[i]));
}

// Files written before there was a 3D mode (format version 1) still load, as 2D per-drone ones.
TEST(SharedMappoTest, VersionOneFilesLoadAsPlanePerDronePolicies) {
  auto policy = MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) + "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok()) << policy.status();
  EXPECT_EQ(policy->spatial_dims(), 2);
  EXPECT_FALSE(policy->shared());
  TIF_EXPECT_OK(policy->CheckCompatible(SwarmConfig{}));
  EXPECT_NE(&policy->actor(0), &policy->actor(1));
}

}  // namespace
}  // namespace tif::sim
