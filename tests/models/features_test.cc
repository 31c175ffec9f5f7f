#include "models/features.h"

#include "models/agent_filter.h"

#include <cmath>
#include <map>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/status_matchers.h"

namespace tif {
namespace {

using ::testing::HasSubstr;
using ::tif::testing::StatusIs;

Eigen::VectorXd Msg(double x, double y, double vx, double vy) {
  Eigen::VectorXd m(4);
  m << x, y, vx, vy;
  return m;
}

Eigen::VectorXd Extract(const std::string& config, const MessageContext& ctx, int num_others) {
  auto extractor =
      FeatureExtractor::Create(*ConfigurationByName(config), SwarmMessageSchema(), num_others);
  EXPECT_TRUE(extractor.ok()) << extractor.status();
  Eigen::VectorXd out(extractor->dimension());
  extractor->Extract(ctx, out);
  return out;
}

class FeatureFormulaTest : public ::testing::Test {
 protected:
  // The sender reported (1, 2) moving (1, 0); two steps ago it was trusted at (0.6, 2) moving
  // (2, 0). The other messages of the step: the receiver's own state and one other peer.
  Eigen::VectorXd m_ = Msg(1.0, 2.0, 1.0, 0.0);
  Eigen::VectorXd r_ = Msg(0.6, 2.0, 2.0, 0.0);
  Eigen::VectorXd own_ = Msg(0.0, 0.0, 1.0, 1.0);
  Eigen::VectorXd peer_ = Msg(4.0, 6.0, 1.0, -1.0);
  MessageContext ctx() {
    MessageContext c;
    c.message = &m_;
    c.reference = &r_;
    c.steps_since_reference = 2;
    c.others = {&own_, &peer_};
    return c;
  }
};

TEST_F(FeatureFormulaTest, Temporal) {
  const Eigen::VectorXd f = Extract("temporal_only", ctx(), 2);
  ASSERT_EQ(f.size(), 5);
  // delta = (m - r) / 2 = (0.2, 0, -0.5, 0)
  EXPECT_NEAR(f(0), std::sqrt(0.04 + 0.25), 1e-12);
  EXPECT_NEAR(f(1), 0.2, 1e-12);
  EXPECT_NEAR(f(2), 0.0, 1e-12);
  EXPECT_NEAR(f(3), -0.5, 1e-12);
  EXPECT_NEAR(f(4), 0.0, 1e-12);
}

TEST_F(FeatureFormulaTest, TemporalWithoutReferenceIsZero) {
  MessageContext c = ctx();
  c.reference = nullptr;
  EXPECT_EQ(Extract("temporal_only", c, 2), Eigen::VectorXd::Zero(5));
}

TEST_F(FeatureFormulaTest, Motion) {
  const Eigen::VectorXd f = Extract("motion_only", ctx(), 2);
  ASSERT_EQ(f.size(), 2);
  EXPECT_NEAR(f(0), 1.0, 1e-12);  // |v|
  // (p - p_r) / 2 = (0.2, 0); predicted per step v_r dt = (0.2, 0): no discrepancy.
  EXPECT_NEAR(f(1), 0.0, 1e-12);
  MessageContext c = ctx();
  c.steps_since_reference = 1;  // (0.4, 0) observed vs (0.2, 0) predicted
  EXPECT_NEAR(Extract("motion_only", c, 2)(1), 0.2, 1e-12);
}

TEST_F(FeatureFormulaTest, InterAgent) {
  const Eigen::VectorXd f = Extract("inter_agent_only", ctx(), 2);
  ASSERT_EQ(f.size(), 5);
  const double d_own = (m_ - own_).norm();   // sqrt(1 + 4 + 0 + 1) = sqrt(6)
  const double d_peer = (m_ - peer_).norm(); // sqrt(9 + 16 + 0 + 1) = sqrt(26)
  EXPECT_NEAR(f(0), std::min(d_own, d_peer), 1e-12);
  EXPECT_NEAR(f(1), std::max(d_own, d_peer), 1e-12);
  EXPECT_NEAR(f(2), (d_own + d_peer) / 2, 1e-12);
  EXPECT_NEAR(f(3), std::max(d_own, d_peer), 1e-12);
  EXPECT_NEAR(f(4), std::min(d_own, d_peer), 1e-12);
  // Sorted: the vector does not depend on the order of the other messages.
  MessageContext swapped = ctx();
  std::swap(swapped.others[0], swapped.others[1]);
  EXPECT_EQ(Extract("inter_agent_only", swapped, 2), f);
}

TEST_F(FeatureFormulaTest, Formation) {
  const Eigen::VectorXd f = Extract("formation_only", ctx(), 2);
  ASSERT_EQ(f.size(), 2);
  // Centroid of (1,2), (0,0), (4,6) = (5/3, 8/3).
  EXPECT_NEAR(f(0), std::hypot(1.0 - 5.0 / 3, 2.0 - 8.0 / 3), 1e-12);
  // Mean velocity ((1,0) + (1,1) + (1,-1)) / 3 = (1, 0): perfectly aligned with (1, 0).
  EXPECT_NEAR(f(1), 1.0, 1e-12);
  Eigen::VectorXd against = Msg(1.0, 2.0, -1.0, 0.0);
  MessageContext c = ctx();
  c.message = &against;
  // Mean velocity (1/3, 0): opposite.
  EXPECT_NEAR(Extract("formation_only", c, 2)(1), -1.0, 1e-12);
}

TEST_F(FeatureFormulaTest, AnomalyPatterns) {
  const Eigen::VectorXd f = Extract("anomaly_patterns_only", ctx(), 2);
  ASSERT_EQ(f.size(), 3);
  // m = (1, 2, 1, 0): mean 1, variance (0 + 1 + 0 + 1) / 4.
  EXPECT_NEAR(f(0), 0.5, 1e-12);
  EXPECT_NEAR(f(1), 2.0 / (1.0 + 1e-9), 1e-12);
  EXPECT_NEAR(f(2), std::sqrt(5.0) / (1.0 + 1e-3), 1e-12);
}

TEST_F(FeatureFormulaTest, ComprehensiveConcatenatesGroupsInOrder) {
  const Eigen::VectorXd f = Extract("comprehensive", ctx(), 2);
  ASSERT_EQ(f.size(), 5 + 2 + 5 + 2);
  EXPECT_EQ(f.segment(0, 5), Extract("temporal_only", ctx(), 2));
  EXPECT_EQ(f.segment(5, 2), Extract("motion_only", ctx(), 2));
  EXPECT_EQ(f.segment(7, 5), Extract("inter_agent_only", ctx(), 2));
  EXPECT_EQ(f.segment(12, 2), Extract("formation_only", ctx(), 2));
}

// Rotating the whole world (every position and velocity) leaves every comprehensive feature
// unchanged once the temporal change is taken in the receiver's heading frame.
TEST(HeadingFrameTest, FeaturesDoNotDependOnWhereNorthIs) {
  auto extractor =
      FeatureExtractor::Create(*ConfigurationByName("comprehensive"), SwarmMessageSchema(), 2);
  ASSERT_TRUE(extractor.ok());
  auto features = [&](double angle) {
    const double c = std::cos(angle), s = std::sin(angle);
    auto rotate = [&](Eigen::VectorXd m) {
      const Eigen::Vector2d p = m.head<2>(), v = m.tail<2>();
      m << c * p.x() - s * p.y(), s * p.x() + c * p.y(), c * v.x() - s * v.y(),
          s * v.x() + c * v.y();
      return m;
    };
    Frame previous, current;
    previous.step = 0;
    previous.own = rotate(Msg(0, 0, 1, 0.2));
    previous.senders = {1, 2};
    previous.messages = {rotate(Msg(-1.6, 1.1, 0.9, 0.1)), rotate(Msg(-1.7, -1.2, 1.1, -0.3))};
    current = previous;
    current.step = 1;
    current.own = rotate(Msg(0.1, 0.02, 1, 0.2));
    current.messages = {rotate(Msg(-1.5, 1.12, 1.0, 0.2)), rotate(Msg(-1.58, -1.23, 1.2, -0.2))};
    FeatureTracker tracker(&*extractor);
    tracker.Commit(previous, {true, true});
    return Eigen::MatrixXd(tracker.Extract(current));
  };
  const Eigen::MatrixXd north = features(0.0);
  for (double angle : {0.3, 1.7, -2.9}) {
    EXPECT_TRUE(features(angle).isApprox(north, 1e-12)) << "angle " << angle;
  }
  // Without the heading frame the change vector would turn with the world.
  EXPECT_EQ(FrameHeading(SwarmMessageSchema(), nullptr, {}), Eigen::Vector2d(1, 0));
}

// Dimensions for a 2D swarm with [x, y, vx, vy] messages: K = N - 1 others per message (the
// N - 2 other peers plus the receiver's own state).
TEST(FeatureConfigurationTest, DimensionsOfAllTwelveForThreeAndTenDrones) {
  const std::map<std::string, std::pair<int, int>> expected = {
      // name: {N = 3 (K = 2), N = 10 (K = 9)}; T = 5, M = 2, I = K + 3, F = 2, A = 3
      {"comprehensive", {14, 21}},       {"temporal_only", {5, 5}},
      {"spatial_temporal", {7, 7}},      {"spatial_aware", {9, 9}},
      {"temporal_inter_agent", {10, 17}}, {"formation_motion", {4, 4}},
      {"motion_only", {2, 2}},           {"full_suite", {17, 24}},
      {"anomaly_patterns_only", {3, 3}}, {"inter_agent_only", {5, 12}},
      {"spatial_inter_agent", {7, 14}},  {"formation_only", {2, 2}},
  };
  ASSERT_EQ(NamedConfigurations().size(), 12u);
  for (const auto& c : NamedConfigurations()) {
    ASSERT_TRUE(expected.count(c.name)) << c.name;
    for (int n : {3, 10}) {
      auto e = FeatureExtractor::Create(c, SwarmMessageSchema(), n - 1);
      ASSERT_TRUE(e.ok()) << e.status();
      const int want = n == 3 ? expected.at(c.name).first : expected.at(c.name).second;
      EXPECT_EQ(e->dimension(), want) << c.name << " N=" << n;
      EXPECT_EQ(static_cast<int>(e->FeatureNames().size()), want) << c.name;
    }
  }
}

TEST(FeatureConfigurationTest, BadConfigurationsAreRejected) {
  EXPECT_THAT(ConfigurationByName("everything"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("comprehensive")));
  MessageSchema generic{6, 2, -1, -1, 0.1};
  EXPECT_THAT(FeatureExtractor::Create(*ConfigurationByName("motion_only"), generic, 2),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("position_offset")));
  // Generic features need no schema semantics.
  auto temporal = FeatureExtractor::Create(*ConfigurationByName("temporal_only"), generic, 2);
  ASSERT_TRUE(temporal.ok());
  EXPECT_EQ(temporal->dimension(), 7);
  MessageSchema overlapping{4, 2, 0, 1, 0.1};
  EXPECT_THAT(ValidateSchema(overlapping),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("overlaps")));
  EXPECT_THAT(ValidateSchema(MessageSchema{4, 2, 0, 2, 0.0}),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("dt")));
}

TEST(MessageValidationTest, WrongSizeAndNonFiniteValues) {
  const MessageSchema s = SwarmMessageSchema();
  EXPECT_THAT(ValidateMessage(s, Eigen::VectorXd::Zero(5), "message from sender 2"),
              StatusIs(absl::StatusCode::kInvalidArgument,
                       HasSubstr("message from sender 2 has 5 values, schema expects 4")));
  Eigen::VectorXd inf = Eigen::VectorXd::Zero(4);
  inf(3) = INFINITY;
  EXPECT_THAT(ValidateMessage(s, inf, "m"),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("value 3")));
  TIF_EXPECT_OK(ValidateMessage(s, Eigen::VectorXd::Zero(4), "m"));
}

}  // namespace
}  // namespace tif
