// tif-server as a process: it starts, reports SERVING on the standard health service, persists
// fits in --data_dir, exits 0 on SIGTERM, and a restart on the same directory serves every
// detector with bit-identical scores while a corrupt file is reported and skipped.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/child_process.h"
#include "common/file_io.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "client/evaluation.h"
#include "client/trust_client.h"
#include "server/trust_core.h"
#include "server/detector_store.h"
#include "server/embedded_server.h"
#include "server/service_core.h"
#include "server/work_pool.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "tests/testing/server_process.h"
#include "tif/v1/trust_service.grpc.pb.h"
// Last: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen headers included after it.
#include "httplib.h"

namespace tif {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

using ::tif::testing::ServerProcess;

tif::v1::Frame ToProto(const Frame& f) { return convert::FrameToProto(f); }

// Scores of drone_0 of swarm s1 for the first 50 frames of `episode`, serialised back to back;
// empty if any call fails.
std::string ScoreFirstFrames(tif::v1::TrustService::Stub& stub, const Episode& episode) {
  std::string scores;
  for (int t = 0; t < 50; ++t) {
    grpc::ClientContext ctx;
    tif::v1::ScoreRequest r;
    r.set_swarm("s1");
    r.set_agent("drone_0");
    *r.mutable_frame() = ToProto(episode[t]);
    tif::v1::ScoreResponse out;
    if (!stub.Score(&ctx, r, &out).ok()) return "";
    scores += out.SerializeAsString();
  }
  return scores;
}

TEST(ServerProcessTest, PersistRestartAndShutDownCleanly) {
  const std::string dir = ::testing::TempDir() + "/tif_server_process_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  const auto baseline = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 6, 900);
  const auto test = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 1, 990);

  std::string first_scores;
  uint64_t drone_0_generation = 0;
  {
    ServerProcess server(dir);
    ASSERT_GT(server.port(), 0) << server.output();
    auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(server.port()),
                                       grpc::InsecureChannelCredentials());
    {
      auto health = grpc::health::v1::Health::NewStub(channel);
      grpc::ClientContext ctx;
      grpc::health::v1::HealthCheckResponse r;
      ASSERT_TRUE(health->Check(&ctx, {}, &r).ok());
      EXPECT_EQ(r.status(), grpc::health::v1::HealthCheckResponse::SERVING);
    }
    auto stub = tif::v1::TrustService::NewStub(channel);
    client::TrustClient fitter("127.0.0.1:" + std::to_string(server.port()));
    const tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
    for (int agent = 0; agent < 2; ++agent) {
      auto fitted = fitter.Fit("s1", "drone_" + std::to_string(agent), spec, baseline[agent]);
      ASSERT_TRUE(fitted.ok()) << fitted.status();
    }
    // A valid id that looks like a temporary file's name is still a detector's.
    auto odd = fitter.Fit("s1", "x.tifm.tmp.0", spec, baseline[0]);
    ASSERT_TRUE(odd.ok()) << odd.status();
    auto refit = fitter.Fit("s1", "drone_0", spec, baseline[0]);
    ASSERT_TRUE(refit.ok()) << refit.status();
    drone_0_generation = refit->generation();
    EXPECT_GE(drone_0_generation, 4u);
    first_scores = ScoreFirstFrames(*stub, test[0][0]);
    ASSERT_FALSE(first_scores.empty());
    EXPECT_EQ(server.Terminate(), 0) << server.output();
    EXPECT_THAT(server.output(), HasSubstr("tif-server: stopped"));
  }
  // Corrupt drone_1's file; drone_0 must still be restored bit for bit.
  const std::string corrupt = dir + "/swarms/s1/drone_1.tifm";
  std::string bytes = *ReadFile(corrupt);
  bytes.resize(bytes.size() / 2);
  ASSERT_TRUE(WriteFileAtomically(corrupt, bytes).ok());
  {
    ServerProcess server(dir);
    ASSERT_GT(server.port(), 0) << server.output();
    EXPECT_THAT(server.output(), HasSubstr("restored 2 detectors"));
    EXPECT_THAT(server.output(), HasSubstr("drone_1.tifm"));
    auto stub = tif::v1::TrustService::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(server.port()), grpc::InsecureChannelCredentials()));
    const std::string second_scores = ScoreFirstFrames(*stub, test[0][0]);
    EXPECT_EQ(second_scores, first_scores);
    grpc::ClientContext ctx;
    tif::v1::GetDetectorRequest g;
    g.set_swarm("s1");
    g.set_agent("drone_1");
    tif::v1::Detector d;
    EXPECT_EQ(stub->GetDetector(&ctx, g, &d).error_code(), grpc::StatusCode::NOT_FOUND);
    // Generations survive the restart and keep increasing.
    grpc::ClientContext get_ctx;
    g.set_agent("drone_0");
    ASSERT_TRUE(stub->GetDetector(&get_ctx, g, &d).ok());
    EXPECT_EQ(d.generation(), drone_0_generation);
    grpc::ClientContext odd_ctx;
    g.set_agent("x.tifm.tmp.0");
    EXPECT_TRUE(stub->GetDetector(&odd_ctx, g, &d).ok());
    client::TrustClient fitter("127.0.0.1:" + std::to_string(server.port()));
    auto refit = fitter.Fit("s1", "drone_0", client::SwarmDetectorSpec(), baseline[0]);
    ASSERT_TRUE(refit.ok()) << refit.status();
    EXPECT_GT(refit->generation(), drone_0_generation);
    EXPECT_EQ(server.Terminate(), 0);
  }
  std::filesystem::remove_all(dir);
}

// A second server on a running one's ports exits 1 with the port named, for each of the three
// ports: it neither aborts nor shares the port (SO_REUSEPORT) and takes some of its connections.
// A free TCP port on loopback (bound and released: a test that must know the port before the
// server prints it).
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(a);
  const bool ok = bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0 &&
                  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &length) == 0;
  close(fd);
  return ok ? ntohs(a.sin_port) : 0;
}

// From the first moment the gRPC port accepts, health says SERVING only once every stored
// detector is restored: a load balancer that trusts the health check never sends a call to a
// replica that would answer NOT_FOUND for a detector it has on disk. A poller asks health and
// then ListDetectors as fast as it can while the server starts on a directory of many stored
// detectors.
TEST(ServerProcessTest, HealthIsServingOnlyOnceTheRestoreIsComplete) {
  const std::string dir = ::testing::TempDir() + "/tif_restore_order_" + std::to_string(getpid());
  std::filesystem::remove_all(dir);
  constexpr int kStored = 300;
  {
    // One fitted model stored under many names: a restore that takes long enough to be seen.
    server::TrustCore core;
    server::WorkPool pool(1, 4);
    server::ServiceCore service(&core, &pool);
    server::FitSession session(core.limits());
    auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                             "/models/policy_3drones.tifp");
    ASSERT_TRUE(policy.ok());
    const auto baseline = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 4, 930);
    tif::v1::FitRequest header;
    header.mutable_header()->set_swarm("s");
    header.mutable_header()->set_agent("drone_0");
    // LOF on every feature group: a large model (its training set), slow to load.
    tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
    spec.set_kind("lof");
    spec.set_feature_configuration("comprehensive");
    *header.mutable_header()->mutable_spec() = spec;
    ASSERT_TRUE(session.Add(header).ok());
    for (int e = 0; e < 4; ++e) {
      for (const Frame& f : baseline[0][e]) {
        tif::v1::FitRequest r;
        r.mutable_frame()->set_episode(e);
        *r.mutable_frame()->mutable_frame() = ToProto(f);
        ASSERT_TRUE(session.Add(r).ok());
      }
    }
    server::CallContext in_process{server::Caller{}};
    ASSERT_TRUE(service.FitAndCommit(in_process, session).ok());
    auto model = core.Model("s", "drone_0");
    ASSERT_TRUE(model.ok());
    server::DetectorStore store(dir);
    for (int i = 0; i < kStored; ++i) {
      const std::string agent = "drone_" + std::to_string(i);
      tif::v1::Detector d = server::DescribeModel("s", agent, **model, 0.1);
      d.set_generation(i + 1);
      ASSERT_TRUE(store.Save(d, **model).ok());
    }
  }
  const int port = FreePort();
  ASSERT_GT(port, 0);
  std::atomic<bool> stop{false};
  std::atomic<int> serving_answers{0};
  std::vector<int> partial_lists;  // detector counts listed while health said SERVING
  std::thread poller([&] {
    grpc::ChannelArguments args;  // reconnect at once, not after gRPC's 1 s backoff
    args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 5);
    args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 5);
    args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 20);
    auto channel = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(port),
                                             grpc::InsecureChannelCredentials(), args);
    auto health = grpc::health::v1::Health::NewStub(channel);
    auto stub = tif::v1::TrustService::NewStub(channel);
    while (!stop.load()) {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
      ctx.set_wait_for_ready(true);  // answered as soon as the port accepts
      grpc::health::v1::HealthCheckResponse r;
      if (!health->Check(&ctx, {}, &r).ok() ||
          r.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
        continue;
      }
      ++serving_answers;
      grpc::ClientContext list_ctx;
      tif::v1::ListDetectorsResponse listed;
      const grpc::Status s = stub->ListDetectors(&list_ctx, {}, &listed);
      if (!s.ok() || listed.detectors_size() < kStored) {
        partial_lists.push_back(s.ok() ? listed.detectors_size() : -1);
      }
    }
  });
  {
    ServerProcess server(dir, {"--grpc_port=" + std::to_string(port)});
    EXPECT_EQ(server.port(), port) << server.output();
    EXPECT_THAT(server.output(), HasSubstr(absl::StrCat("restored ", kStored, " detectors")));
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    stop = true;
    poller.join();
    EXPECT_EQ(server.Terminate(), 0) << server.output();
  }
  EXPECT_GT(serving_answers.load(), 0);
  EXPECT_THAT(partial_lists, ::testing::IsEmpty());
  std::filesystem::remove_all(dir);
}

// SIGTERM gives calls in flight the grace period, and nothing else: a client that keeps an idle
// channel open does not hold the stop (it once held it for the whole grace). Shown by what
// happens, not by how long it takes: with a grace far longer than any test may run, the server
// stops as soon as its last call ends (none: at once; an open stream: when its client ends it,
// and it is still answered after the stop began); with a short grace, a stream still open is
// cancelled and the server says so.
namespace {

using StreamPtr = std::unique_ptr<
    grpc::ClientReaderWriter<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse>>;

// One exchange on the stream: true when the server answered.
bool Exchange(const StreamPtr& stream) {
  tif::v1::StreamFilterRequest r;
  r.set_swarm("s");
  tif::v1::StreamFilterResponse out;
  return stream->Write(r) && stream->Read(&out);
}

std::unique_ptr<tif::v1::TrustService::Stub> ConnectedStub(const ServerProcess& server) {
  auto stub = tif::v1::TrustService::NewStub(
      grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  tif::v1::ListDetectorsResponse out;
  EXPECT_TRUE(stub->ListDetectors(&ctx, {}, &out).ok());  // the channel is connected, idle
  return stub;
}

constexpr char kLongGrace[] = "--shutdown_grace_s=3600";  // longer than ctest lets a test run
constexpr char kCancelled[] = "calls still in flight after the grace period";

}  // namespace

TEST(ServerProcessTest, AnIdleChannelDoesNotHoldTheShutdown) {
  ServerProcess server("", {kLongGrace});
  ASSERT_GT(server.port(), 0) << server.output();
  auto stub = ConnectedStub(server);
  // It stops, with no call cancelled, although the channel stays open and the grace is an hour.
  // (Not caught here: a stop that passes the grace to gRPC's Shutdown(deadline), which in 1.51
  // drops an idle connection after a few seconds by itself; that difference is one of time.)
  EXPECT_EQ(server.Terminate(), 0) << server.output();
  EXPECT_THAT(server.output(), HasSubstr("tif-server: stopped"));
  EXPECT_THAT(server.output(), Not(HasSubstr(kCancelled)));
}

TEST(ServerProcessTest, AStreamInFlightIsServedUntilItEndsThenTheServerStops) {
  ServerProcess server("", {kLongGrace});
  ASSERT_GT(server.port(), 0) << server.output();
  auto stub = ConnectedStub(server);
  grpc::ClientContext stream_ctx;
  StreamPtr stream = stub->StreamFilter(&stream_ctx);
  ASSERT_TRUE(Exchange(stream));
  server.Signal(SIGTERM);
  ASSERT_TRUE(server.WaitForOutput("tif-server: shutting down (SIGTERM)")) << server.output();
  // The stop has begun and the call in flight is still answered: it has the grace period.
  EXPECT_TRUE(Exchange(stream)) << server.output();
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  // Its end, not the grace (an hour), lets the server stop.
  EXPECT_TRUE(server.WaitForOutput("tif-server: stopped")) << server.output();
  EXPECT_EQ(server.Terminate(), 0) << server.output();
  EXPECT_THAT(server.output(), Not(HasSubstr(kCancelled)));
}

TEST(ServerProcessTest, AStreamStillOpenAfterTheGraceIsCancelled) {
  ServerProcess server("", {"--shutdown_grace_s=1"});
  ASSERT_GT(server.port(), 0) << server.output();
  auto stub = ConnectedStub(server);
  grpc::ClientContext stream_ctx;
  StreamPtr stream = stub->StreamFilter(&stream_ctx);
  ASSERT_TRUE(Exchange(stream));
  EXPECT_EQ(server.Terminate(), 0) << server.output();
  EXPECT_THAT(server.output(), HasSubstr(absl::StrCat("1 ", kCancelled)));
  tif::v1::StreamFilterResponse out;
  EXPECT_FALSE(stream->Read(&out));
  EXPECT_FALSE(stream->Finish().ok());
}

TEST(ServerProcessTest, APortInUseIsAClearExitOne) {
  ServerProcess first("");
  ASSERT_GT(first.port(), 0) << first.output();
  ASSERT_GT(first.http_port(), 0);
  ASSERT_GT(first.metrics_port(), 0);
  const std::vector<std::pair<std::string, int>> ports = {
      {"--grpc_port", first.port()}, {"--http_port", first.http_port()},
      {"--metrics_port", first.metrics_port()}};
  for (const auto& [flag, port] : ports) {
    std::vector<std::string> args = {TIF_SERVER_BIN, "--host=127.0.0.1", "--grpc_port=0",
                                      "--http_port=0", "--metrics_port=0"};
    args.push_back(flag + "=" + std::to_string(port));
    auto second = ChildProcess::Start(args);
    ASSERT_TRUE(second.ok()) << second.status();
    // It exits by itself: the output closes.
    second->WaitForOutput("tif-server: serving", std::chrono::seconds(20));
    EXPECT_THAT(second->output(), Not(HasSubstr("tif-server: serving"))) << flag;
    EXPECT_THAT(second->output(), HasSubstr(std::to_string(port))) << flag;
    EXPECT_EQ(second->Terminate(std::chrono::seconds(5)), 1) << flag << ": " << second->output();
  }
  // The first server still answers on every port.
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(first.address(), grpc::InsecureChannelCredentials()));
  for (int i = 0; i < 12; ++i) {  // connections would have been shared out between the two
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckResponse r;
    ASSERT_TRUE(health->Check(&ctx, {}, &r).ok());
  }
  EXPECT_EQ(first.Terminate(), 0);
}

// A TCP connection to 127.0.0.1:port that sends `preface` and then nothing; -1 on failure.
int IdleConnection(int port, const std::string& preface) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0 ||
      (!preface.empty() && ::send(fd, preface.data(), preface.size(), MSG_NOSIGNAL) < 0)) {
    ::close(fd);
    return -1;
  }
  return fd;
}

double Percentile99(std::vector<double> ms) {
  std::sort(ms.begin(), ms.end());
  return ms[std::min(ms.size() - 1, static_cast<size_t>(0.99 * ms.size()))];
}

// Idle and slow clients cost the server sockets, not threads: with 1,000 idle HTTP connections
// (some mid-request) on the REST and metrics ports and 200 half-open gRPC connections, a
// control client's REST, gRPC and /metrics requests still answer promptly.
TEST(ServerProcessTest, IdleConnectionsDoNotDelayOtherClients) {
  ServerProcess server("", {"--shutdown_grace_s=0.5"});
  ASSERT_GT(server.port(), 0) << server.output();
  std::vector<int> idle;
  for (int i = 0; i < 1000; ++i) {
    // Silent connections, and ones that stopped in the middle of their headers.
    const int port = i % 4 == 3 ? server.metrics_port() : server.http_port();
    idle.push_back(IdleConnection(port, i % 2 == 0 ? "" : "POST /v1/detectors HTTP/1.1\r\nHost: x"));
  }
  for (int i = 0; i < 200; ++i) {
    idle.push_back(IdleConnection(server.port(), i % 2 == 0 ? "" : "PRI * HTTP/2.0\r\n\r\nSM"));
  }
  const int opened = static_cast<int>(std::count_if(idle.begin(), idle.end(), [](int fd) { return fd >= 0; }));
  EXPECT_EQ(opened, 1200);
  httplib::Client rest("127.0.0.1", server.http_port());
  httplib::Client metrics("127.0.0.1", server.metrics_port());
  rest.set_connection_timeout(2);
  metrics.set_connection_timeout(2);
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  // One untimed call each first: connecting is not what is measured.
  ASSERT_TRUE(rest.Get("/healthz"));
  ASSERT_TRUE(metrics.Get("/metrics"));
  {
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckResponse r;
    ASSERT_TRUE(health->Check(&ctx, {}, &r).ok());
  }
  std::vector<double> rest_ms, grpc_ms, metrics_ms;
  auto timed = [](auto call, std::vector<double>& out) {
    const auto started = std::chrono::steady_clock::now();
    const bool ok = call();
    out.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count());
    return ok;
  };
  for (int i = 0; i < 200; ++i) {
    EXPECT_TRUE(timed([&] {
      auto r = rest.Get("/v1/detectors");
      return r && r->status == 200;
    }, rest_ms)) << "REST request " << i;
    EXPECT_TRUE(timed([&] {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
      grpc::health::v1::HealthCheckResponse r;
      return health->Check(&ctx, {}, &r).ok();
    }, grpc_ms)) << "gRPC request " << i;
    EXPECT_TRUE(timed([&] {
      auto r = metrics.Get("/metrics");
      return r && r->status == 200;
    }, metrics_ms)) << "metrics request " << i;
  }
  std::printf("with %d idle connections: p99 REST %.2f ms, gRPC %.2f ms, /metrics %.2f ms\n",
              opened, Percentile99(rest_ms), Percentile99(grpc_ms), Percentile99(metrics_ms));
  EXPECT_LT(Percentile99(rest_ms), 50);
  EXPECT_LT(Percentile99(grpc_ms), 50);
  EXPECT_LT(Percentile99(metrics_ms), 50);
  for (int fd : idle) {
    if (fd >= 0) ::close(fd);
  }
  EXPECT_EQ(server.Terminate(), 0);
}

// The evaluation gives the same numbers whether the service runs in the client's process or as
// a separate tif-server: remote mode adds transport, never a different answer.
TEST(ServerProcessTest, RemoteAndEmbeddedEvaluationsAgree) {
  auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                           "/models/policy_3drones.tifp");
  ASSERT_TRUE(policy.ok());
  client::EvaluationOptions options;
  options.baseline_episodes = 6;
  options.episodes = 2;
  client::ScenarioSpec spec;
  spec.compromise.type = sim::CompromiseType::kNoise;
  spec.compromise.rate = 0.2;
  auto evaluate = [&](const std::string& address) {
    client::TrustClient trust(address);
    client::Evaluator evaluator(sim::SwarmConfig{}, &*policy, &trust, options);
    return evaluator.Run(spec);
  };
  ServerProcess server("");
  ASSERT_GT(server.port(), 0) << server.output();
  auto remote = evaluate(server.address());
  ASSERT_TRUE(remote.ok()) << remote.status();
  server::EmbeddedServer embedded;
  auto local = evaluate(embedded.address());
  ASSERT_TRUE(local.ok()) << local.status();
  ASSERT_EQ(remote->arms.size(), local->arms.size());
  for (size_t i = 0; i < local->arms.size(); ++i) {
    const client::ArmResult& a = remote->arms[i];
    const client::ArmResult& b = local->arms[i];
    EXPECT_EQ(a.arm, b.arm);
    EXPECT_EQ(a.episode_errors, b.episode_errors) << a.arm;
    EXPECT_EQ(a.detection.true_positives, b.detection.true_positives) << a.arm;
    EXPECT_EQ(a.detection.false_positives, b.detection.false_positives) << a.arm;
    EXPECT_EQ(a.detection.false_negatives, b.detection.false_negatives) << a.arm;
  }
  EXPECT_GT(remote->Arm("tif")->detection.true_positives, 0);
  EXPECT_EQ(server.Terminate(), 0);
}

}  // namespace
}  // namespace tif
