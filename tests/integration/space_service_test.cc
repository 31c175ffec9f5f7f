// The third dimension through the service, end to end, with the committed 5-drone 3D policy: a
// tif-server process fits every drone's default detector from clean 3D flights (messages
// [x, y, z, vx, vy, vz], schema spatial_dims 3), then filters a closed-loop flight under offset
// attacks in every direction of space (its recoveries feed the policy), is killed with -9 and
// comes back from its data dir with bit-identical scores.
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/convert.h"
#include "sim/baseline_recorder.h"
#include "sim/compromise.h"
#include "sim/episode_metrics.h"
#include "sim/mappo_policy.h"
#include "sim/swarm_env.h"
#include "tests/testing/server_process.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif {
namespace {

using ::tif::testing::ServerProcess;

struct FlightFigures {
  int compromised = 0, flagged = 0, caught = 0;
  double formation_error = 0;  // mean over steps and drones
};

// Flies `episodes` closed-loop flights of `config` under `attack`, with `filter` (may be null)
// between the channel and the policy.
FlightFigures Fly(const sim::SwarmConfig& config, const sim::MappoPolicy& policy,
                  const sim::CompromiseSpec& attack, client::ServiceFilter* filter, int episodes) {
  FlightFigures f;
  auto env = sim::SwarmEnv::Create(config, std::make_unique<sim::CompromisedChannel>(attack));
  EXPECT_TRUE(env.ok()) << env.status();
  if (filter != nullptr) (*env)->set_inbox_filter(filter);
  std::vector<Eigen::VectorXd> actions(config.num_agents);
  double error_sum = 0;
  int error_count = 0;
  for (int e = 0; e < episodes; ++e) {
    if (filter != nullptr) filter->Reset();
    auto obs = (*env)->Reset(5100 + e);
    EXPECT_TRUE(obs.ok()) << obs.status();
    for (int t = 0; t < config.max_steps; ++t) {
      for (int i = 0; i < config.num_agents; ++i) actions[i] = policy.Act(i, (*obs)[i]);
      auto step = (*env)->Step(actions);
      EXPECT_TRUE(step.ok()) << step.status();
      if (!step.ok()) return f;
      for (int i = 0; i < config.num_agents; ++i) {
        error_sum += step->infos[i].formation_error;
        ++error_count;
        for (const sim::ReceivedMessage& m : step->infos[i].inbox.messages) {
          f.compromised += m.compromised;
          f.flagged += m.flagged;
          f.caught += m.compromised && m.flagged;
        }
      }
      *obs = std::move(step->observations);
    }
  }
  f.formation_error = error_sum / error_count;
  return f;
}

// drone_0's scores of 40 frames of a fresh clean 3D flight, serialised; empty when a call fails.
std::string ProbeScores(const ServerProcess& server, const std::vector<Frame>& frames) {
  auto stub = tif::v1::TrustService::NewStub(
      grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  std::string out;
  {
    // The closed-loop flight left the agent at its last step: probe a new episode.
    grpc::ClientContext ctx;
    tif::v1::ResetAgentRequest reset;
    reset.set_name("swarms/space/agents/drone_0");
    tif::v1::ResetAgentResponse done;
    if (const grpc::Status s = stub->ResetAgent(&ctx, reset, &done); !s.ok()) {
      ADD_FAILURE() << "ResetAgent: " << s.error_message();
      return "";
    }
  }
  for (int t = 0; t < 40; ++t) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    tif::v1::ScoreRequest r;
    r.set_swarm("space");
    r.set_agent("drone_0");
    *r.mutable_frame() = convert::FrameToProto(frames[t]);
    tif::v1::ScoreResponse response;
    if (const grpc::Status s = stub->Score(&ctx, r, &response); !s.ok()) {
      ADD_FAILURE() << "Score at frame " << t << ": " << s.error_message();
      return "";
    }
    out += response.SerializeAsString();
  }
  return out;
}

TEST(SpaceServiceTest, ThreeDimensionalSwarmFitsFiltersRecoversAndSurvivesAKill) {
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_5drones_3d.tifp");
  ASSERT_TRUE(policy.ok()) << policy.status();
  ASSERT_EQ(policy->spatial_dims(), 3);
  const sim::SwarmConfig config = policy->Swarm();
  auto baseline = sim::RecordBaseline(config, *policy, {}, 20, 5000);
  ASSERT_TRUE(baseline.ok()) << baseline.status();
  auto probe = sim::RecordBaseline(config, *policy, {}, 1, 5050);
  ASSERT_TRUE(probe.ok());
  ASSERT_EQ((*baseline)[0][0][0].messages[0].size(), 6);

  const std::string dir = ::testing::TempDir() + "/tif_space_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  auto server = std::make_unique<ServerProcess>(dir);
  ASSERT_GT(server->port(), 0);
  client::TrustClient c(server->address());
  for (int i = 0; i < config.num_agents; ++i) {
    auto fitted = c.Fit("space", absl::StrCat("drone_", i), client::SwarmDetectorSpec(0.1, 3),
                        (*baseline)[i]);
    ASSERT_TRUE(fitted.ok()) << fitted.status();
    EXPECT_EQ(fitted->spec().schema().spatial_dims(), 3);
    EXPECT_EQ(fitted->spec().kind(), "dynamics");
  }

  // Offsets of 4 m in uniformly random directions of space on 20% of the links' messages.
  sim::CompromiseSpec attack;
  attack.type = sim::CompromiseType::kOffset;
  attack.rate = 0.2;
  attack.offset_m = 4;
  client::ServiceFilter filter(&c, "space");
  const FlightFigures tif = Fly(config, *policy, attack, &filter, 3);
  const FlightFigures none = Fly(config, *policy, attack, nullptr, 3);
  ASSERT_GT(tif.compromised, 500);
  const double recall = static_cast<double>(tif.caught) / tif.compromised;
  const double precision = static_cast<double>(tif.caught) / std::max(1, tif.flagged);
  std::printf("3D, %d drones: recall %.3f, precision %.3f; formation error %.4f m filtered, "
              "%.4f m unfiltered\n",
              config.num_agents, recall, precision, tif.formation_error, none.formation_error);
  EXPECT_GT(recall, 0.9);
  EXPECT_GT(precision, 0.9);
  EXPECT_LT(tif.formation_error, none.formation_error);

  // Kill -9 and restart on the same data dir: the detectors come back with the same scores.
  const std::string before = ProbeScores(*server, (*probe)[0][0]);
  ASSERT_FALSE(before.empty());
  server->Kill();
  server = std::make_unique<ServerProcess>(dir);
  ASSERT_GT(server->port(), 0);
  EXPECT_EQ(ProbeScores(*server, (*probe)[0][0]), before);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tif
