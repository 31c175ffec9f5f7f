// Latency and throughput of the trust service over loopback, against an empty RPC on the same
// server in the same run (the standard health Check). The server runs in this process on
// 127.0.0.1 with the production adapter; clients use real TCP connections.
//   build/bin/service_bench [--calls 5000] [--streams 4] [--seconds 5]
// Prints a table: p50/p90/p99 of each call, the ratio of p50 to the empty RPC's, and the stream
// throughput in messages per second for 3-drone swarm steps (6 messages a request).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "client/trust_client.h"
#include "server/grpc_service.h"
#include "server/trust_core.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "tif/v1/trust_service.grpc.pb.h"

ABSL_FLAG(int, calls, 5000, "calls per latency measurement");
ABSL_FLAG(int, streams, 4, "concurrent streams for the throughput measurement");
ABSL_FLAG(double, seconds, 5.0, "duration of the throughput measurement");
ABSL_FLAG(std::string, policy, "models/policy_3drones.tifp", "policy that flies the baseline");

namespace tif {
namespace {

using Clock = std::chrono::steady_clock;

tif::v1::Frame ToProto(const Frame& f) { return convert::FrameToProto(f); }

struct Percentiles {
  double p50, p90, p99;
};

template <typename Call>
Percentiles Measure(int calls, const Call& call) {
  std::vector<double> us;
  us.reserve(calls);
  for (int i = 0; i < calls / 10; ++i) call(i);  // warm-up
  for (int i = 0; i < calls; ++i) {
    const auto start = Clock::now();
    call(i);
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
  }
  std::sort(us.begin(), us.end());
  return {us[us.size() / 2], us[us.size() * 9 / 10], us[us.size() * 99 / 100]};
}

int Main() {
  auto policy = sim::MappoPolicy::LoadFile(absl::GetFlag(FLAGS_policy));
  if (!policy.ok()) {
    std::fprintf(stderr, "service_bench: %s\n", policy.status().ToString().c_str());
    return 1;
  }
  const auto baseline = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 30, 600000);
  const auto test = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 4, 610000);

  server::TrustCore core;
  server::WorkPool pool(2, 16);
  server::ServiceCore core_service(&core, &pool);
  server::TrustGrpcService service(&core_service);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  auto server = builder.BuildAndStart();
  auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                     grpc::InsecureChannelCredentials());
  auto stub = tif::v1::TrustService::NewStub(channel);
  auto health = grpc::health::v1::Health::NewStub(channel);

  client::TrustClient fitter("127.0.0.1:" + std::to_string(port));
  const tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
  for (int agent = 0; agent < 3; ++agent) {
    auto fitted = fitter.Fit("bench", "drone_" + std::to_string(agent), spec, baseline[agent]);
    if (!fitted.ok()) {
      std::fprintf(stderr, "service_bench: %s\n", fitted.status().ToString().c_str());
      return 1;
    }
  }
  // Frames of test episode 0, replayed; Filter needs increasing steps, so each pass resets.
  std::vector<tif::v1::Frame> frames;
  for (const Frame& f : test[0][0]) frames.push_back(ToProto(f));
  const int calls = absl::GetFlag(FLAGS_calls);

  const Percentiles empty = Measure(calls, [&](int) {
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckResponse r;
    health->Check(&ctx, {}, &r);
  });
  const Percentiles score = Measure(calls, [&](int i) {
    grpc::ClientContext ctx;
    tif::v1::ScoreRequest r;
    r.set_swarm("bench");
    r.set_agent("drone_0");
    *r.mutable_frame() = frames[i % frames.size()];
    tif::v1::ScoreResponse out;
    stub->Score(&ctx, r, &out);
  });
  const Percentiles filter = Measure(calls, [&](int i) {
    if (i % frames.size() == 0) {
      grpc::ClientContext ctx;
      tif::v1::ResetAgentRequest reset;
      reset.set_swarm("bench");
      reset.set_agent("drone_0");
      tif::v1::ResetAgentResponse ok;
      stub->ResetAgent(&ctx, reset, &ok);
    }
    grpc::ClientContext ctx;
    tif::v1::FilterRequest r;
    r.set_swarm("bench");
    r.set_agent("drone_0");
    *r.mutable_frame() = frames[i % frames.size()];
    tif::v1::FilterResponse out;
    stub->Filter(&ctx, r, &out);
  });

  // Throughput: concurrent bidirectional streams, each filtering whole swarm steps (3 agents).
  // Each stream filters its own swarm copy so that streams do not contend for one agent's lock.
  const int streams = absl::GetFlag(FLAGS_streams);
  for (int s = 0; s < streams; ++s) {
    for (int agent = 0; agent < 3; ++agent) {
      auto model = core.Model("bench", "drone_" + std::to_string(agent));
      core.Install("bench" + std::to_string(s), "drone_" + std::to_string(agent), *model, 0)
          .IgnoreError();
    }
  }
  std::vector<std::vector<tif::v1::StreamFilterRequest>> steps(streams);
  for (int s = 0; s < streams; ++s) {
    for (size_t t = 0; t < test[0][1].size(); ++t) {
      tif::v1::StreamFilterRequest r;
      r.set_swarm("bench" + std::to_string(s));
      r.set_reset(t == 0);
      for (int agent = 0; agent < 3; ++agent) {
        auto* af = r.add_frames();
        af->set_agent("drone_" + std::to_string(agent));
        *af->mutable_frame() = ToProto(test[agent][1][t]);
      }
      steps[s].push_back(std::move(r));
    }
  }
  std::atomic<int64_t> messages{0};
  std::atomic<bool> failed{false};
  const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(absl::GetFlag(FLAGS_seconds)));
  const auto started = Clock::now();
  std::vector<std::thread> workers;
  for (int s = 0; s < streams; ++s) {
    workers.emplace_back([&, s] {
      auto own = tif::v1::TrustService::NewStub(grpc::CreateCustomChannel(
          "127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials(), [&] {
            grpc::ChannelArguments args;
            args.SetInt("tif.bench.stream", s);  // a separate connection per stream
            return args;
          }()));
      grpc::ClientContext ctx;
      auto stream = own->StreamFilter(&ctx);
      tif::v1::StreamFilterResponse resp;
      for (size_t t = 0; Clock::now() < until; t = (t + 1) % steps[s].size()) {
        if (!stream->Write(steps[s][t]) || !stream->Read(&resp)) {
          failed = true;
          break;
        }
        messages += 6;
      }
      stream->WritesDone();
      if (!stream->Finish().ok()) failed = true;
    });
  }
  for (auto& w : workers) w.join();
  const double elapsed = std::chrono::duration<double>(Clock::now() - started).count();

  std::printf("| call (3-drone swarm, loopback) | p50 us | p90 us | p99 us | p50 / empty RPC |\n");
  std::printf("|---|---|---|---|---|\n");
  auto row = [&](const char* name, const Percentiles& p) {
    std::printf("| %s | %.1f | %.1f | %.1f | %.2fx |\n", name, p.p50, p.p90, p.p99,
                p.p50 / empty.p50);
  };
  row("empty RPC (health Check)", empty);
  row("Score, one agent's frame (2 messages)", score);
  row("Filter, one agent's frame (2 messages)", filter);
  std::printf("\nStreamFilter: %d concurrent streams x whole-swarm steps (3 agents, 6 messages a "
              "request) for %.1f s: %.0f messages/s%s\n",
              streams, elapsed, messages.load() / elapsed, failed ? " (with stream errors)" : "");
  server->Shutdown();
  return failed ? 1 : 0;
}

}  // namespace
}  // namespace tif

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return tif::Main();
}
