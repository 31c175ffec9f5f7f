// Faults of the tif-server process: kill -9 at random moments (also in the middle of fits), then
// a restart on the same data dir; a data dir that stops accepting writes; a deleted detector
// across restarts; a client riding out a restart.
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "sim/compromise.h"
#include "sim/swarm_env.h"
#include "client/evaluation.h"
#include "client/trust_client.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/trust_core.h"
#include "server/embedded_server.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "tests/testing/recordings.h"
#include "tests/testing/server_process.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif {
namespace {

using ::testing::HasSubstr;
using ::tif::testing::ServerProcess;

// Shared recordings: a small baseline and a probe episode, from the committed policy.
struct Recordings {
  const sim::SwarmBaseline& baseline = tif::testing::PolicyFlights(6, 4100);
  const sim::SwarmBaseline& probe = tif::testing::PolicyFlights(1, 4200);
};

const Recordings& GetRecordings() {
  static const Recordings* r = new Recordings;
  return *r;
}

// Detector variants, so agents differ: the contamination sets the threshold.
tif::v1::DetectorSpec Variant(int v) {
  tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
  spec.set_contamination(0.03 + 0.01 * v);
  return spec;
}
constexpr int kVariants = 4;

// Scores of the first 30 probe frames of drone 0, serialised: equal strings are bit-identical
// scores. Empty when a call fails.
std::string ProbeScores(tif::v1::TrustService::Stub& stub, const std::string& swarm,
                        const std::string& agent) {
  std::string out;
  for (int t = 0; t < 30; ++t) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    tif::v1::ScoreRequest r;
    r.set_swarm(swarm);
    r.set_agent(agent);
    *r.mutable_frame() = convert::FrameToProto(GetRecordings().probe[0][0][t]);
    tif::v1::ScoreResponse response;
    if (!stub.Score(&ctx, r, &response).ok()) return "";
    out += response.SerializeAsString();
  }
  return out;
}

std::unique_ptr<tif::v1::TrustService::Stub> StubFor(const ServerProcess& server) {
  return tif::v1::TrustService::NewStub(
      grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
}

// What each variant scores, from an in-process reference service (fitting is deterministic).
const std::map<int, std::string>& ReferenceScores() {
  static const auto* ref = [] {
    auto* out = new std::map<int, std::string>;
    server::EmbeddedServer embedded;
    client::TrustClient c(embedded.address());
    auto stub = tif::v1::TrustService::NewStub(
        grpc::CreateChannel(embedded.address(), grpc::InsecureChannelCredentials()));
    for (int v = 0; v < kVariants; ++v) {
      EXPECT_TRUE(c.Fit("ref", "drone_0", Variant(v), GetRecordings().baseline[0]).ok());
      (*out)[v] = ProbeScores(*stub, "ref", "drone_0");
    }
    return out;
  }();
  return *ref;
}

std::string TempDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/" + name + "_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  return dir;
}

// Ids of every shape the id rule allows ([A-Za-z0-9_.-], 1..128 characters, not "." or ".."),
// among them ones that look like the store's own file names.
const std::vector<std::string>& AgentIds() {
  static const auto* ids = new std::vector<std::string>{
      "drone_0", "x.tifm.tmp.0", "-", "...", "_", std::string(128, 'Z'), "9.tifm", "a-b_c.d"};
  return *ids;
}

uint64_t GenerationOf(tif::v1::TrustService::Stub& stub, const std::string& agent) {
  grpc::ClientContext ctx;
  tif::v1::GetDetectorRequest get;
  get.set_swarm("crash");
  get.set_agent(agent);
  tif::v1::Detector d;
  return stub.GetDetector(&ctx, get, &d).ok() ? d.generation() : 0;
}

// 24 cycles of: start the server on the data dir, check every detector whose Fit ever returned
// OK is back with bit-identical scores and its generation, start fits of new and existing agents
// (ids of every allowed shape) on 3 threads, and kill -9 the server after a random delay (often
// while fits are in flight). A detector is lost when its last OK fit is not served after the
// restart (or is served with other scores); a generation must never go back.
TEST(CrashRestartTest, KillNineNeverLosesAnAcknowledgedDetector) {
  const std::string dir = TempDir("tif_crash");
  const auto& reference = ReferenceScores();
  std::mt19937 rng(7);
  // agent -> variant of its last acknowledged fit; in-flight fits: agent -> variant attempted.
  std::map<std::string, int> acknowledged;
  std::map<std::string, int> unknown;  // agents whose last fit was cut: outcome not known
  std::map<std::string, uint64_t> generation;  // of the last acknowledged fit
  uint64_t highest_generation = 0;             // of any acknowledged fit so far
  int cycles = 0, fits_ok = 0, fits_cut = 0, lost = 0, half_written = 0, checked = 0;
  int generations_back = 0;
  for (int cycle = 0; cycle < 24; ++cycle) {
    ServerProcess server(dir);
    ASSERT_GT(server.port(), 0) << server.output();
    EXPECT_THAT(server.output(), HasSubstr("(0 skipped)")) << "a file was half-written";
    if (server.output().find("(0 skipped)") == std::string::npos) ++half_written;
    auto stub = StubFor(server);
    for (const auto& [agent, variant] : acknowledged) {
      ++checked;
      if (ProbeScores(*stub, "crash", agent) != reference.at(variant)) {
        ++lost;
        ADD_FAILURE() << "cycle " << cycle << ": " << agent << " (variant " << variant
                      << ") is not served as acknowledged";
      }
      if (generation.count(agent) && GenerationOf(*stub, agent) != generation[agent]) {
        ++generations_back;
        ADD_FAILURE() << "cycle " << cycle << ": " << agent << " has generation "
                      << GenerationOf(*stub, agent) << ", acknowledged " << generation[agent];
      }
    }
    // Fits on three threads; eight agents, so refits of existing agents happen too.
    const uint64_t cycle_floor = highest_generation;
    std::mutex mu;
    std::map<std::string, int> attempted;
    std::atomic<bool> stop{false};
    std::vector<std::thread> fitters;
    for (int t = 0; t < 3; ++t) {
      const uint32_t seed = rng();
      fitters.emplace_back([&, seed] {
        std::mt19937 local(seed);
        // No retries: a fit cut by the kill must report failure, not wait for the restart.
        client::TrustClient c(server.address(), "", client::RetryPolicy{1});
        while (!stop.load()) {
          const std::string agent = AgentIds()[local() % AgentIds().size()];
          const int variant = static_cast<int>(local() % kVariants);
          {
            std::lock_guard<std::mutex> lock(mu);
            if (attempted.count(agent)) continue;  // one fit per agent at a time
            attempted[agent] = variant;
          }
          auto d = c.Fit("crash", agent, Variant(variant), GetRecordings().baseline[0]);
          std::lock_guard<std::mutex> lock(mu);
          attempted.erase(agent);
          if (d.ok()) {
            acknowledged[agent] = variant;
            unknown.erase(agent);
            ++fits_ok;
            // A refit gets a larger generation than the agent's last, and any fit after a
            // restart one larger than every fit acknowledged before it.
            if ((generation.count(agent) && d->generation() <= generation[agent]) ||
                d->generation() <= cycle_floor) {
              ++generations_back;
              ADD_FAILURE() << agent << ": generation " << d->generation() << " after "
                            << (generation.count(agent) ? generation[agent] : cycle_floor);
            }
            highest_generation = std::max(highest_generation, d->generation());
            generation[agent] = d->generation();
          } else {
            ++fits_cut;
            // The outcome of a cut fit is unknown: the old or the new detector may serve.
            acknowledged.erase(agent);
            generation.erase(agent);
            unknown[agent] = variant;
          }
        }
      });
    }
    // Kill at a random moment after this cycle acknowledged a fit (so slow builds, e.g. under
    // ASan, still make progress); the other fitters are usually mid-fit then.
    int acknowledged_before;
    {
      std::lock_guard<std::mutex> lock(mu);
      acknowledged_before = fits_ok;
    }
    for (int waited = 0; waited < 3000; ++waited) {
      {
        std::lock_guard<std::mutex> lock(mu);
        if (fits_ok > acknowledged_before) break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(rng() % 300));
    stop = true;  // no new fits: the ones in flight now are the ones the kill cuts
    server.Kill();
    for (auto& f : fitters) f.join();
    ++cycles;
    // Resolve unknown outcomes right away on a restart: the agent must be served with one of
    // the variants it was ever fitted with or be absent, and its file must not be corrupt.
    ServerProcess check(dir);
    ASSERT_GT(check.port(), 0) << check.output();
    auto check_stub = StubFor(check);
    for (const auto& [agent, variant] : unknown) {
      const std::string scores = ProbeScores(*check_stub, "crash", agent);
      bool known = scores.empty();  // absent: never acknowledged, fine
      for (const auto& [v, ref] : reference) known = known || scores == ref;
      EXPECT_TRUE(known) << agent << " is served with scores of no fit";
      // Whatever it is now is what a restart serves: adopt it as acknowledged.
      if (!scores.empty()) {
        for (const auto& [v, ref] : reference) {
          if (scores == ref) acknowledged[agent] = v;
        }
        generation[agent] = GenerationOf(*check_stub, agent);
        highest_generation = std::max(highest_generation, generation[agent]);
      }
    }
    unknown.clear();
    check.Kill();
  }
  std::printf("crash-restart: %d kill -9 cycles, %d fits acknowledged, %d cut by the kill, "
              "%d detector checks after restarts, %d lost, %d half-written files, %d generations "
              "gone back (highest %llu)\n",
              cycles, fits_ok, fits_cut, checked, lost, half_written, generations_back,
              static_cast<unsigned long long>(highest_generation));
  EXPECT_EQ(generations_back, 0);
  EXPECT_GE(cycles, 20);
  EXPECT_GE(fits_ok, cycles);
  EXPECT_GT(fits_cut, 0) << "no fit was ever in flight at a kill: the test did not test that";
  EXPECT_EQ(lost, 0);
  std::filesystem::remove_all(dir);
}

// Starts a server whose writes to files fail with EFBIG, as on a full disk: RLIMIT_FSIZE is
// inherited at spawn, so it is lowered around the spawn only.
std::unique_ptr<ServerProcess> StartWithFullDisk(const std::string& dir) {
  rlimit saved;
  getrlimit(RLIMIT_FSIZE, &saved);
  rlimit full = saved;
  full.rlim_cur = 0;
  setrlimit(RLIMIT_FSIZE, &full);
  auto server = std::make_unique<ServerProcess>(dir);
  setrlimit(RLIMIT_FSIZE, &saved);
  return server;
}

// A Fit that cannot be stored fails, and the previous detector keeps serving (and is what a
// restart restores); a new agent that cannot be stored is not served at all.
TEST(StorageFaultTest, FullDiskOrUnwritableDirFailsTheFitAndKeepsTheOldDetector) {
  const std::string dir = TempDir("tif_full_disk");
  const auto& reference = ReferenceScores();
  const auto& baseline = GetRecordings().baseline[0];
  {
    ServerProcess server(dir);
    client::TrustClient c(server.address());
    ASSERT_TRUE(c.Fit("disk", "drone_0", Variant(0), baseline).ok());
    EXPECT_EQ(server.Terminate(), 0);
  }
  {
    auto server = StartWithFullDisk(dir);
    ASSERT_GT(server->port(), 0) << server->output();
    client::TrustClient c(server->address(), "", client::RetryPolicy{1});
    auto refit = c.Fit("disk", "drone_0", Variant(1), baseline);
    ASSERT_FALSE(refit.ok());
    EXPECT_EQ(refit.status().code(), absl::StatusCode::kResourceExhausted) << refit.status();
    EXPECT_THAT(std::string(refit.status().message()), HasSubstr("previous one"));
    auto fresh = c.Fit("disk", "drone_1", Variant(1), baseline);
    ASSERT_FALSE(fresh.ok());
    auto stub = StubFor(*server);
    EXPECT_EQ(ProbeScores(*stub, "disk", "drone_0"), reference.at(0));  // the old one serves
    EXPECT_EQ(ProbeScores(*stub, "disk", "drone_1"), "");               // never served
    EXPECT_EQ(server->Terminate(), 0);
  }
  // The swarm's directory cannot hold files (a file is where the directory should be).
  {
    ServerProcess server(dir);
    client::TrustClient c(server.address(), "", client::RetryPolicy{1});
    ASSERT_TRUE(WriteFileAtomically(dir + "/swarms/blocked", "not a directory").ok());
    auto blocked = c.Fit("blocked", "drone_0", Variant(0), baseline);
    EXPECT_FALSE(blocked.ok());
    auto stub = StubFor(server);
    EXPECT_EQ(ProbeScores(*stub, "blocked", "drone_0"), "");
    EXPECT_EQ(ProbeScores(*stub, "disk", "drone_0"), reference.at(0));
    server.Kill();
  }
  {
    ServerProcess server(dir);
    EXPECT_THAT(server.output(), HasSubstr("restored 1 detectors"));
    auto stub = StubFor(server);
    EXPECT_EQ(ProbeScores(*stub, "disk", "drone_0"), reference.at(0));
    EXPECT_EQ(server.Terminate(), 0);
  }
  std::filesystem::remove_all(dir);
}

// A deleted detector stays deleted across a restart (its file goes before it does).
TEST(StorageFaultTest, DeletedDetectorsDoNotComeBack) {
  const std::string dir = TempDir("tif_delete");
  {
    ServerProcess server(dir);
    client::TrustClient c(server.address());
    ASSERT_TRUE(c.Fit("del", "drone_0", Variant(0), GetRecordings().baseline[0]).ok());
    ASSERT_TRUE(c.Fit("del", "drone_1", Variant(0), GetRecordings().baseline[1]).ok());
    auto stub = StubFor(server);
    grpc::ClientContext ctx;
    tif::v1::DeleteDetectorRequest del;
    del.set_swarm("del");
    del.set_agent("drone_0");
    tif::v1::DeleteDetectorResponse out;
    ASSERT_TRUE(stub->DeleteDetector(&ctx, del, &out).ok());
    server.Kill();
  }
  ServerProcess server(dir);
  EXPECT_THAT(server.output(), HasSubstr("restored 1 detectors"));
  auto stub = StubFor(server);
  EXPECT_EQ(ProbeScores(*stub, "del", "drone_0"), "");
  EXPECT_NE(ProbeScores(*stub, "del", "drone_1"), "");
  std::filesystem::remove_all(dir);
}

// Kills the server at the 250th filter step of a closed-loop run and restarts it on the same
// port 700 ms later; the client retries with backoff and the run finishes.
class KillAtStep final : public sim::InboxFilter {
 public:
  KillAtStep(sim::InboxFilter* inner, int at, std::function<void()> kill)
      : inner_(inner), at_(at), kill_(std::move(kill)) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override {
    if (++calls_ == at_) kill_();
    return inner_->Filter(step, inboxes);
  }

 private:
  sim::InboxFilter* inner_;
  int at_;
  std::function<void()> kill_;
  int calls_ = 0;
};

TEST(ReconnectTest, ClientRidesOutAServerRestart) {
  const std::string dir = TempDir("tif_reconnect");
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  auto server = std::make_unique<ServerProcess>(dir);
  ASSERT_GT(server->port(), 0);
  const int port = server->port();
  client::TrustClient c(server->address());
  const sim::SwarmConfig config;
  for (int i = 0; i < config.num_agents; ++i) {
    ASSERT_TRUE(c.Fit("rc", absl::StrCat("drone_", i), Variant(0), GetRecordings().baseline[i]).ok());
  }
  client::ServiceFilter service(&c, "rc");
  std::thread restarter;
  KillAtStep killer(&service, 250, [&] {
    server->Kill();
    restarter = std::thread([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(700));
      server = std::make_unique<ServerProcess>(dir, std::vector<std::string>{
                                                        absl::StrCat("--grpc_port=", port)});
    });
  });
  sim::CompromiseSpec noise;
  auto env = sim::SwarmEnv::Create(config, std::make_unique<sim::CompromisedChannel>(noise));
  ASSERT_TRUE(env.ok());
  (*env)->set_inbox_filter(&killer);
  std::vector<Eigen::VectorXd> actions(config.num_agents);
  int steps = 0;
  for (int e = 0; e < 3; ++e) {
    service.Reset();
    auto obs = (*env)->Reset(900 + e);
    ASSERT_TRUE(obs.ok());
    for (int t = 0; t < config.max_steps; ++t) {
      for (int i = 0; i < config.num_agents; ++i) actions[i] = (*policy).Act(i, (*obs)[i]);
      auto step = (*env)->Step(actions);
      ASSERT_TRUE(step.ok()) << "episode " << e << " step " << t << ": " << step.status();
      *obs = std::move(step->observations);
      ++steps;
    }
  }
  if (restarter.joinable()) restarter.join();
  EXPECT_EQ(steps, 3 * config.max_steps);
  EXPECT_GT(c.retries(), 0);
  std::printf("reconnect: the run finished after %d retries across the restart\n", c.retries());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tif
