// The service core as the one door: every entry point authorizes the call it is given, so no
// adapter (and no handler added later) can act on an agent without the caller's credentials
// being checked; and the composition both tif-server and the embedded server are built from.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>
#include <unistd.h>

#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/convert.h"
#include "server/auth.h"
#include "server/detector_store.h"
#include "server/embedded_server.h"
#include "server/service_core.h"
#include "server/service_host.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tests/testing/recordings.h"
#include "tests/testing/status_matchers.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif::server {
namespace {

using ::testing::HasSubstr;
using ::tif::testing::StatusIs;

constexpr char kAlpha[] = "Bearer alpha-token-0123456789";
constexpr char kBeta[] = "Bearer beta-token-0123456789";

const sim::SwarmBaseline& Baseline() { return tif::testing::PolicyFlights(4, 7100); }

CallContext CallWith(const std::string& authorization) {
  Caller caller;
  caller.authorization = authorization;
  caller.address = "127.0.0.1";
  return CallContext(std::move(caller));
}

tif::v1::FitRequest Header(const std::string& swarm, const std::string& agent) {
  tif::v1::FitRequest header;
  header.mutable_header()->set_swarm(swarm);
  header.mutable_header()->set_agent(agent);
  *header.mutable_header()->mutable_spec() = client::SwarmDetectorSpec();
  return header;
}

// A whole baseline for drone 0, added to `session` directly (as a handler that skipped
// AddToFit would).
void FillSession(FitSession& session, const std::string& swarm, const std::string& agent) {
  ASSERT_TRUE(session.Add(Header(swarm, agent)).ok());
  for (int e = 0; e < static_cast<int>(Baseline()[0].size()); ++e) {
    for (const Frame& f : Baseline()[0][e]) {
      tif::v1::FitRequest r;
      r.mutable_frame()->set_episode(e);
      *r.mutable_frame()->mutable_frame() = convert::FrameToProto(f);
      ASSERT_TRUE(session.Add(r).ok());
    }
  }
}

class ServiceCoreAuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    policy_ = *AuthPolicy::Parse("alpha alpha-token-0123456789\nbeta beta-token-0123456789\n");
    AuthGate gate;
    gate.policy = &policy_;
    gate.on_failure = [this](const absl::Status&) { ++failures_; };
    service_ = std::make_unique<ServiceCore>(&core_, &pool_, nullptr, gate);
    CallContext owner = CallWith(kAlpha);
    FitSession session(core_.limits());
    FillSession(session, "alpha", "drone_0");
    ASSERT_TRUE(service_->FitAndCommit(owner, session).ok());
    failures_ = 0;
  }

  tif::v1::Frame FirstFrame() const { return convert::FrameToProto(Baseline()[0][0][0]); }

  // Runs every entry point on swarm alpha with `authorization` and expects each refused with
  // `code`, once (one failure counted per call), with nothing changed.
  void ExpectEveryEntryPointRefused(const std::string& authorization, absl::StatusCode code) {
    auto call = [&] { return CallWith(authorization); };
    int expected_failures = failures_;
    auto refused = [&](const absl::Status& s, const char* what) {
      EXPECT_THAT(s, StatusIs(code)) << what;
      EXPECT_EQ(failures_, ++expected_failures) << what << ": one check per call";
    };
    tif::v1::ScoreRequest score;
    score.set_swarm("alpha");
    score.set_agent("drone_0");
    *score.mutable_frame() = FirstFrame();
    { auto c = call(); refused(service_->Score(c, score).status(), "Score"); }
    tif::v1::FilterRequest filter;
    filter.set_swarm("alpha");
    filter.set_agent("drone_0");
    *filter.mutable_frame() = FirstFrame();
    { auto c = call(); refused(service_->Filter(c, filter).status(), "Filter"); }
    tif::v1::StreamFilterRequest step;
    step.set_swarm("alpha");
    step.set_reset(true);
    step.add_frames()->set_agent("drone_0");
    *step.mutable_frames(0)->mutable_frame() = FirstFrame();
    { auto c = call(); refused(service_->StreamStep(c, step).status(), "StreamStep"); }
    tif::v1::GetDetectorRequest get;
    get.set_name("swarms/alpha/agents/drone_0");  // by name: the core resolves it first
    { auto c = call(); refused(service_->GetDetector(c, get).status(), "GetDetector"); }
    tif::v1::ListDetectorsRequest list;
    list.set_parent("swarms/alpha");
    { auto c = call(); refused(service_->ListDetectors(c, list).status(), "ListDetectors"); }
    tif::v1::ResetAgentRequest reset;
    reset.set_name("swarms/alpha/agents/drone_0");
    { auto c = call(); refused(service_->ResetAgent(c, reset), "ResetAgent"); }
    tif::v1::DeleteDetectorRequest del;
    del.set_name("swarms/alpha/agents/drone_0");
    { auto c = call(); refused(service_->DeleteAndCommit(c, del), "DeleteAndCommit"); }
    FitSession header_only(core_.limits());
    { auto c = call(); refused(service_->AddToFit(c, header_only, Header("alpha", "drone_1")),
                               "AddToFit"); }
    FitSession session(core_.limits());
    FillSession(session, "alpha", "drone_1");
    { auto c = call(); refused(service_->FitAndCommit(c, session).status(), "FitAndCommit"); }
    // Nothing was changed: the detector is there, no second one was fitted.
    EXPECT_EQ(core_.num_agents(), 1);
    EXPECT_TRUE(core_.Model("alpha", "drone_0").ok());
  }

  TrustCore core_;
  WorkPool pool_{1, 4};
  AuthPolicy policy_;
  int failures_ = 0;
  std::unique_ptr<ServiceCore> service_;
};

TEST_F(ServiceCoreAuthTest, EveryEntryPointRefusesACallerWithoutAToken) {
  ExpectEveryEntryPointRefused("", absl::StatusCode::kUnauthenticated);
}

TEST_F(ServiceCoreAuthTest, EveryEntryPointRefusesAnotherSwarmsToken) {
  ExpectEveryEntryPointRefused(kBeta, absl::StatusCode::kPermissionDenied);
}

TEST_F(ServiceCoreAuthTest, TheOwnersCallsRun) {
  CallContext call = CallWith(kAlpha);
  tif::v1::ScoreRequest score;
  score.set_swarm("alpha");
  score.set_agent("drone_0");
  *score.mutable_frame() = FirstFrame();
  EXPECT_TRUE(service_->Score(call, score).ok());
  tif::v1::GetDetectorRequest get;
  get.set_name("swarms/alpha/agents/drone_0");
  EXPECT_TRUE(service_->GetDetector(call, get).ok());
  EXPECT_EQ(failures_, 0);
}

// An authorization is for the swarm it was given on: a call admitted on one swarm (REST checks
// the path's before it parses the body) is checked again on any other the request names.
TEST_F(ServiceCoreAuthTest, AnAdmissionCoversOnlyItsOwnSwarm) {
  CallContext call = CallWith(kAlpha);
  ASSERT_TRUE(service_->Admit(call, "alpha").ok());
  tif::v1::ScoreRequest other;
  other.set_swarm("beta");
  other.set_agent("drone_0");
  *other.mutable_frame() = FirstFrame();
  EXPECT_THAT(service_->Score(call, other), StatusIs(absl::StatusCode::kPermissionDenied));
  EXPECT_EQ(failures_, 1);
  CallContext foreign = CallWith(kBeta);
  EXPECT_THAT(service_->Admit(foreign, "alpha"), StatusIs(absl::StatusCode::kPermissionDenied));
}

// The composition both binaries use: a port that cannot be had is a clear error, not a server
// that serves nothing.
TEST(ServiceHostTest, StartFailsWithAClearStatusWhenThePortIsTaken) {
  ServiceHostOptions any_port;  // 127.0.0.1:0
  auto first = ServiceHost::Start(std::move(any_port));
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_GT((*first)->port(), 0);
  ServiceHostOptions options;
  options.address = absl::StrCat("127.0.0.1:", (*first)->port());
  auto second = ServiceHost::Start(std::move(options));
  EXPECT_THAT(second, StatusIs(absl::StatusCode::kUnavailable,
                               HasSubstr(absl::StrCat("127.0.0.1:", (*first)->port()))));
}

// Stored detectors are in the core before the port accepts a call; what could not be read is
// reported, not half-loaded.
TEST(ServiceHostTest, RestoresTheStoreBeforeServing) {
  const std::string dir = ::testing::TempDir() + "/tif_host_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  DetectorStore store(dir);
  {
    ServiceHostOptions options;
    options.store = &store;
    auto host = ServiceHost::Start(std::move(options));
    ASSERT_TRUE(host.ok()) << host.status();
    EXPECT_EQ((*host)->restored().loaded, 0u);
    CallContext call{Caller{}};
    FitSession session((*host)->service().limits());
    FillSession(session, "s", "drone_0");
    ASSERT_TRUE((*host)->service().FitAndCommit(call, session).ok());
  }
  {
    std::ofstream(dir + "/swarms/s/broken.tifm") << "not a detector";
    ServiceHostOptions options;
    options.store = &store;
    auto host = ServiceHost::Start(std::move(options));
    ASSERT_TRUE(host.ok()) << host.status();
    EXPECT_EQ((*host)->restored().loaded, 1u);
    EXPECT_EQ((*host)->restored().skipped.size(), 1u);
    auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", (*host)->port()),
                                       grpc::InsecureChannelCredentials());
    auto stub = tif::v1::TrustService::NewStub(channel);
    grpc::ClientContext context;
    tif::v1::GetDetectorRequest get;
    get.set_name("swarms/s/agents/drone_0");
    tif::v1::Detector detector;
    EXPECT_TRUE(stub->GetDetector(&context, get, &detector).ok());
    EXPECT_EQ(detector.agent(), "drone_0");
  }
  std::filesystem::remove_all(dir);
}

// The restore window made observable: while the stored detectors are installed, nothing answers
// on the service's port (not health, not a call): a replica that answered then would list, or
// say NOT_FOUND for, detectors it has on disk. The hook runs in the window, every time, so the
// test does not depend on a poller happening to sample it.
TEST(ServiceHostTest, NothingAnswersOnThePortWhileTheStoreIsRestored) {
  const std::string dir = ::testing::TempDir() + "/tif_window_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  DetectorStore store(dir);
  int port = 0;
  {
    ServiceHostOptions options;
    options.store = &store;
    auto host = ServiceHost::Start(std::move(options));
    ASSERT_TRUE(host.ok()) << host.status();
    port = (*host)->port();
    CallContext call{Caller{}};
    for (const char* agent : {"drone_0", "drone_1"}) {
      FitSession session((*host)->service().limits());
      FillSession(session, "s", agent);
      ASSERT_TRUE((*host)->service().FitAndCommit(call, session).ok());
    }
  }
  const std::string address = absl::StrCat("127.0.0.1:", port);
  const auto list = [&] {
    auto stub = tif::v1::TrustService::NewStub(
        grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    tif::v1::ListDetectorsResponse listed;
    const grpc::Status s = stub->ListDetectors(&context, {}, &listed);
    return s.ok() ? listed.detectors_size() : -1;
  };
  std::vector<std::string> in_window;  // what was installed; and what the port answered then
  ServiceHostOptions options;
  options.store = &store;
  options.health_service = true;
  options.address = address;
  options.on_restored = [&](const std::string& swarm, const std::string& agent) {
    const int listed = list();
    in_window.push_back(absl::StrCat(swarm, "/", agent,
                                     listed < 0 ? "" : absl::StrCat(": listed ", listed)));
  };
  auto host = ServiceHost::Start(std::move(options));
  ASSERT_TRUE(host.ok()) << host.status();
  EXPECT_THAT(in_window, ::testing::UnorderedElementsAre("s/drone_0", "s/drone_1"));
  EXPECT_EQ(list(), 2) << "after the restore the port answers with every detector";
  std::filesystem::remove_all(dir);
}

TEST(EmbeddedServerTest, StartGivesAServerOnLoopback) {
  auto embedded = EmbeddedServer::Start();
  ASSERT_TRUE(embedded.ok()) << embedded.status();
  EXPECT_THAT((*embedded)->address(), ::testing::StartsWith("127.0.0.1:"));
  auto channel = grpc::CreateChannel((*embedded)->address(), grpc::InsecureChannelCredentials());
  auto stub = tif::v1::TrustService::NewStub(channel);
  grpc::ClientContext context;
  tif::v1::ListDetectorsRequest list;
  tif::v1::ListDetectorsResponse response;
  EXPECT_TRUE(stub->ListDetectors(&context, list, &response).ok());
}

}  // namespace
}  // namespace tif::server
