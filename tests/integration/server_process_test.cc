// tif-server as a process: it starts, reports SERVING on the standard health service, persists
// fits in --data_dir, exits 0 on SIGTERM, and a restart on the same directory serves every
// detector with bit-identical scores while a corrupt file is reported and skipped.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <string>
#include <thread>

#include "common/file_io.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "client/trust_client.h"
#include "server/trust_core.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "tif/v1/trust_service.grpc.pb.h"

extern char** environ;

namespace tif {
namespace {

using ::testing::HasSubstr;

class ServerProcess {
 public:
  explicit ServerProcess(const std::string& data_dir) {
    int out[2];
    EXPECT_EQ(pipe(out), 0);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDERR_FILENO);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    std::vector<std::string> args = {TIF_SERVER_BIN, "--grpc_port=0", "--http_port=0",
                                      "--metrics_port=0", "--data_dir=" + data_dir};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    EXPECT_EQ(posix_spawn(&pid_, TIF_SERVER_BIN, &actions, nullptr, argv.data(), environ), 0);
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    fd_ = out[0];
    // Read until the server says it serves (or 20 s pass).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (output_.find("tif-server: serving") == std::string::npos &&
           std::chrono::steady_clock::now() < deadline) {
      char buf[4096];
      const ssize_t n = read(fd_, buf, sizeof(buf));
      if (n <= 0) break;
      output_.append(buf, n);
    }
    std::smatch m;
    if (std::regex_search(output_, m, std::regex(R"(listening on 127\.0\.0\.1:(\d+) \(gRPC\))"))) {
      port_ = std::stoi(m[1]);
    }
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (fd_ >= 0) close(fd_);
  }
  // SIGTERM, then the exit status (or -1 if it did not exit within 15 s).
  int Terminate() {
    kill(pid_, SIGTERM);
    for (int i = 0; i < 150; ++i) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        Drain();
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return -1;
  }
  void Drain() {
    char buf[4096];
    ssize_t n;
    fcntl(fd_, F_SETFL, O_NONBLOCK);
    while ((n = read(fd_, buf, sizeof(buf))) > 0) output_.append(buf, n);
  }
  int port() const { return port_; }
  const std::string& output() const { return output_; }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  int port_ = 0;
  std::string output_;
};

tif::v1::Frame ToProto(const Frame& f) { return server::FrameToProto(f); }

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
    EXPECT_THAT(server.output(), HasSubstr("restored 1 detectors"));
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
    EXPECT_EQ(server.Terminate(), 0);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tif
