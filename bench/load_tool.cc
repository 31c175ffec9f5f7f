// Load against a trust service on loopback: many concurrent filter streams (callback API, one
// per client, each step a whole swarm's frames) plus unary Score calls (callback API, one in
// flight per client), for a bounded time. Reports throughput, latency percentiles, errors by
// code, and the server's resident memory after the warm-up and at the end.
//
//   build/bin/load_tool --spawn build/bin/tif-server [--clients 16] [--agents_per_client 4]
//       [--duration_s 60] [--warmup_s 10] [--max_rss_growth 0.10]
//   build/bin/load_tool --server 127.0.0.1:50051 --server_pid 1234 ...
//
// With --spawn the tool starts the server itself (free ports, in memory). Exit status 1 on any
// error, or when --max_rss_growth is given and the resident memory grew more than that after
// the warm-up; so the soak test in ctest is this tool with a bound.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <mutex>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "common/channel_security.h"
#include "common/child_process.h"
#include "grpcpp/grpcpp.h"
#include "proto/convert.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"
#include "tif/v1/trust_service.grpc.pb.h"

ABSL_FLAG(std::string, server, "", "address of a running server (or use --spawn)");
ABSL_FLAG(int, server_pid, 0, "its process id, for memory figures");
ABSL_FLAG(std::string, spawn, "", "start this tif-server binary on free loopback ports");
ABSL_FLAG(int, clients, 16, "concurrent clients: one stream and one unary caller each");
ABSL_FLAG(int, agents_per_client, 4, "agents of each client's swarm");
ABSL_FLAG(double, duration_s, 60, "measured seconds (after the warm-up)");
ABSL_FLAG(double, warmup_s, 10, "seconds of load before measuring");
ABSL_FLAG(double, max_rss_growth, -1, "fail when memory grows more than this share (-1: off)");
ABSL_FLAG(std::string, policy, "models/policy_3drones.tifp", "policy that flies the recordings");
ABSL_FLAG(std::string, token_file, "", "file whose first line is the bearer token (or TIF_TOKEN)");
ABSL_FLAG(std::string, tls_ca, "", "PEM CA that verifies --server: TLS");
ABSL_FLAG(std::string, tls_cert, "", "PEM client certificate for mutual TLS (with --tls_key)");
ABSL_FLAG(std::string, tls_key, "", "PEM key of --tls_cert");

namespace tif {
namespace {

using Clock = std::chrono::steady_clock;

// Latencies and errors of one kind of call, over every client. Thread-safe.
class CallStats {
 public:
  void Record(double seconds) {
    std::lock_guard<std::mutex> lock(mu_);
    latencies_.push_back(seconds);
  }
  void Error(grpc::StatusCode code) {
    std::lock_guard<std::mutex> lock(mu_);
    ++errors_[code];
  }
  size_t count() const {
    std::lock_guard<std::mutex> lock(mu_);
    return latencies_.size();
  }
  int64_t errors() const {
    std::lock_guard<std::mutex> lock(mu_);
    int64_t n = 0;
    for (const auto& [code, count] : errors_) n += count;
    return n;
  }
  std::string ErrorText() const {
    std::lock_guard<std::mutex> lock(mu_);
    std::string out;
    for (const auto& [code, count] : errors_) absl::StrAppend(&out, " code ", code, ": ", count);
    return out.empty() ? " none" : out;
  }
  double Percentile(double q) {
    std::lock_guard<std::mutex> lock(mu_);
    if (latencies_.empty()) return 0;
    std::sort(latencies_.begin(), latencies_.end());
    return latencies_[std::min(latencies_.size() - 1, static_cast<size_t>(q * latencies_.size()))];
  }

 private:
  mutable std::mutex mu_;
  std::vector<double> latencies_;
  std::map<grpc::StatusCode, int64_t> errors_;
};

// What every client replays: recorded episodes of the 3-drone swarm, agent a of a client
// receiving what drone (a mod 3) received.
struct Workload {
  sim::SwarmBaseline baseline;  // for Fit
  sim::SwarmBaseline flights;   // replayed
  int agents = 4;
  std::string token;            // bearer token, empty for none
};

void Authorize(grpc::ClientContext& context, const Workload& w) {
  if (!w.token.empty()) context.AddMetadata("authorization", "Bearer " + w.token);
}

struct Run {
  std::atomic<bool> measuring{false};
  std::atomic<bool> stop{false};
  CallStats stream;
  CallStats unary;
  std::atomic<int64_t> messages{0};
};

// One client's filter stream: a request with every agent's frame, the next one when the answer
// came (and the write completed).
class StreamDriver final
    : public grpc::ClientBidiReactor<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse> {
 public:
  StreamDriver(tif::v1::TrustService::Stub* stub, const Workload* w, Run* run, int client)
      : w_(w), run_(run), swarm_(absl::StrCat("load-", client)) {
    context_.AddMetadata(client::kSwarmRoutingHeader, swarm_);
    Authorize(context_, *w_);
    stub->async()->StreamFilter(&context_, this);
    Next();
    StartCall();
  }
  void OnWriteDone(bool ok) override {
    if (ok) Completed();
  }
  void OnReadDone(bool ok) override {
    if (!ok) return;  // OnDone follows
    if (run_->measuring) {
      run_->stream.Record(std::chrono::duration<double>(Clock::now() - sent_).count());
      run_->messages += messages_in_request_;
    }
    Completed();
  }
  void OnDone(const grpc::Status& s) override {
    if (!s.ok() && !run_->stop) run_->stream.Error(s.error_code());
    std::lock_guard<std::mutex> lock(mu_);
    done_ = true;
    cv_.notify_all();
  }
  void Wait() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return done_; });
  }

 private:
  // The write and the read of a step both finished: send the next step (or close).
  void Completed() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (++completed_ < 2) return;
      completed_ = 0;
    }
    if (run_->stop) {
      StartWritesDone();
      return;
    }
    Next();
  }
  void Next() {
    const auto& episodes = w_->flights[0];
    const int steps = static_cast<int>(episodes[0].size());
    const int episode = (step_ / steps) % static_cast<int>(episodes.size());
    const int t = step_ % steps;
    request_.Clear();
    request_.set_swarm(swarm_);
    request_.set_reset(t == 0);
    messages_in_request_ = 0;
    for (int a = 0; a < w_->agents; ++a) {
      auto* f = request_.add_frames();
      f->set_agent(absl::StrCat("drone_", a));
      *f->mutable_frame() = convert::FrameToProto(w_->flights[a % 3][episode][t]);
      messages_in_request_ += f->frame().messages_size();
    }
    ++step_;
    sent_ = Clock::now();
    StartWrite(&request_);
    StartRead(&response_);
  }

  const Workload* w_;
  Run* run_;
  std::string swarm_;
  grpc::ClientContext context_;
  tif::v1::StreamFilterRequest request_;
  tif::v1::StreamFilterResponse response_;
  Clock::time_point sent_;
  int64_t step_ = 0;
  int messages_in_request_ = 0;
  std::mutex mu_;
  std::condition_variable cv_;
  int completed_ = 0;
  bool done_ = false;
};

// One client's unary Score calls, one in flight at a time, on the client's "probe" agent:
// Score evaluates the frame after the agent's last filtered step, so it cannot share an agent
// with a stream that is filtering other steps.
class UnaryDriver {
 public:
  UnaryDriver(tif::v1::TrustService::Stub* stub, const Workload* w, Run* run, int client)
      : stub_(stub), w_(w), run_(run), swarm_(absl::StrCat("load-", client)) {
    Issue();
  }
  void Wait() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return done_; });
  }

 private:
  struct Call {
    grpc::ClientContext context;
    tif::v1::ScoreRequest request;
    tif::v1::ScoreResponse response;
    Clock::time_point sent;
  };
  void Issue() {
    if (run_->stop) {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
      cv_.notify_all();
      return;
    }
    auto* call = new Call;
    call->context.AddMetadata(client::kSwarmRoutingHeader, swarm_);
    Authorize(call->context, *w_);
    call->request.set_swarm(swarm_);
    call->request.set_agent("probe");
    const auto& episode = w_->flights[n_ % 3][0];
    *call->request.mutable_frame() = convert::FrameToProto(episode[n_ % episode.size()]);
    ++n_;
    call->sent = Clock::now();
    stub_->async()->Score(&call->context, &call->request, &call->response,
                          [this, call](grpc::Status s) {
                            if (!s.ok()) {
                              run_->unary.Error(s.error_code());
                            } else if (run_->measuring) {
                              run_->unary.Record(
                                  std::chrono::duration<double>(Clock::now() - call->sent).count());
                            }
                            delete call;
                            Issue();
                          });
  }

  tif::v1::TrustService::Stub* stub_;
  const Workload* w_;
  Run* run_;
  std::string swarm_;
  int64_t n_ = 0;
  std::mutex mu_;
  std::condition_variable cv_;
  bool done_ = false;
};

int Main() {
  std::optional<ChildProcess> spawned;
  std::string address = absl::GetFlag(FLAGS_server);
  int pid = absl::GetFlag(FLAGS_server_pid);
  if (!absl::GetFlag(FLAGS_spawn).empty()) {
    auto child = ChildProcess::Start({absl::GetFlag(FLAGS_spawn), "--host=127.0.0.1",
                                      "--grpc_port=0", "--http_port=-1", "--metrics_port=-1",
                                      "--max_agents=100000", "--shutdown_grace_s=1"});
    if (!child.ok()) {
      std::fprintf(stderr, "load_tool: %s\n", child.status().ToString().c_str());
      return 1;
    }
    spawned.emplace(*std::move(child));
    spawned->WaitForOutput("tif-server: serving", std::chrono::seconds(20));
    std::smatch m;
    const std::string out = spawned->output();
    if (!std::regex_search(out, m, std::regex(R"(listening on 127\.0\.0\.1:(\d+) \(gRPC)"))) {
      std::fprintf(stderr, "load_tool: the server did not start:\n%s\n", out.c_str());
      return 1;
    }
    address = absl::StrCat("127.0.0.1:", m[1].str());
    pid = spawned->pid();
  }
  if (address.empty()) {
    std::fprintf(stderr, "load_tool: give --server host:port or --spawn path/to/tif-server\n");
    return 2;
  }
  auto policy = sim::MappoPolicy::LoadFile(absl::GetFlag(FLAGS_policy));
  if (!policy.ok()) {
    std::fprintf(stderr, "load_tool: %s\n", policy.status().ToString().c_str());
    return 1;
  }
  Workload w;
  w.agents = absl::GetFlag(FLAGS_agents_per_client);
  auto token = ResolveToken(absl::GetFlag(FLAGS_token_file), "");
  auto credentials = ChannelCredentialsFor(
      {absl::GetFlag(FLAGS_tls_ca), absl::GetFlag(FLAGS_tls_cert), absl::GetFlag(FLAGS_tls_key)});
  if (!token.ok() || !credentials.ok()) {
    std::fprintf(stderr, "load_tool: %s\n",
                 (!token.ok() ? token.status() : credentials.status()).ToString().c_str());
    return 1;
  }
  w.token = *token;
  w.baseline = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 6, 61000);
  w.flights = *sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, 4, 62000);
  const int clients = absl::GetFlag(FLAGS_clients);
  std::printf("load_tool: fitting %d agents on %s...\n", clients * (w.agents + 1),
              address.c_str());
  std::fflush(stdout);
  {
    client::TrustClient fitter(address, w.token, client::RetryPolicy{}, *credentials);
    for (int c = 0; c < clients; ++c) {
      for (int a = 0; a <= w.agents; ++a) {
        const std::string agent = a < w.agents ? absl::StrCat("drone_", a) : "probe";
        auto d = fitter.Fit(absl::StrCat("load-", c), agent, client::SwarmDetectorSpec(),
                            w.baseline[a % 3]);
        if (!d.ok()) {
          std::fprintf(stderr, "load_tool: %s\n", d.status().ToString().c_str());
          return 1;
        }
      }
    }
  }
  Run run;
  // One channel per client: separate HTTP/2 connections, as separate simulators would have.
  std::vector<std::unique_ptr<tif::v1::TrustService::Stub>> stubs;
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  for (int c = 0; c < clients; ++c) {
    stubs.push_back(tif::v1::TrustService::NewStub(
        grpc::CreateCustomChannel(address, *credentials, args)));
  }
  std::vector<std::unique_ptr<StreamDriver>> streams;
  std::vector<std::unique_ptr<UnaryDriver>> unaries;
  for (int c = 0; c < clients; ++c) {
    streams.push_back(std::make_unique<StreamDriver>(stubs[c].get(), &w, &run, c));
    unaries.push_back(std::make_unique<UnaryDriver>(stubs[c].get(), &w, &run, c));
  }
  const double warmup = absl::GetFlag(FLAGS_warmup_s), duration = absl::GetFlag(FLAGS_duration_s);
  std::printf("load_tool: %d clients, warm-up %.0f s, then %.0f s measured\n", clients, warmup,
              duration);
  std::fflush(stdout);
  std::this_thread::sleep_for(std::chrono::duration<double>(warmup));
  const int64_t rss_start = pid > 0 ? ResidentBytesOf(pid) : 0;
  run.measuring = true;
  const auto started = Clock::now();
  int64_t rss_peak = rss_start;
  for (double t = 0; t < duration; t += 1.0) {
    std::this_thread::sleep_for(std::chrono::seconds(1));
    if (pid > 0) rss_peak = std::max(rss_peak, ResidentBytesOf(pid));
    if (static_cast<int>(t + 1) % 10 == 0) {
      std::printf("load_tool: %.0f s: %zu stream steps, %zu unary calls, %lld errors\n", t + 1,
                  run.stream.count(), run.unary.count(),
                  static_cast<long long>(run.stream.errors() + run.unary.errors()));
      std::fflush(stdout);
    }
  }
  run.measuring = false;
  const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
  const int64_t rss_end = pid > 0 ? ResidentBytesOf(pid) : 0;
  run.stop = true;
  for (auto& s : streams) s->Wait();
  for (auto& u : unaries) u->Wait();

  const double growth = rss_start > 0 ? static_cast<double>(rss_end - rss_start) / rss_start : 0;
  std::printf("\n| measure | value |\n|---|---|\n");
  std::printf("| clients (stream + unary caller each) | %d, %d agents each |\n", clients, w.agents);
  std::printf("| measured | %.1f s after %.0f s of warm-up |\n", seconds, warmup);
  std::printf("| stream steps/s (whole-swarm requests) | %.0f |\n", run.stream.count() / seconds);
  std::printf("| messages scored and filtered/s (streams) | %.0f |\n", run.messages / seconds);
  std::printf("| stream step latency p50 / p99 / p99.9 | %.0f / %.0f / %.0f us |\n",
              1e6 * run.stream.Percentile(0.5), 1e6 * run.stream.Percentile(0.99),
              1e6 * run.stream.Percentile(0.999));
  std::printf("| unary Score calls/s | %.0f |\n", run.unary.count() / seconds);
  std::printf("| unary latency p50 / p99 / p99.9 | %.0f / %.0f / %.0f us |\n",
              1e6 * run.unary.Percentile(0.5), 1e6 * run.unary.Percentile(0.99),
              1e6 * run.unary.Percentile(0.999));
  std::printf("| errors (streams / unary) | %lld (%s) / %lld (%s) |\n",
              static_cast<long long>(run.stream.errors()), run.stream.ErrorText().c_str(),
              static_cast<long long>(run.unary.errors()), run.unary.ErrorText().c_str());
  if (pid > 0) {
    std::printf("| server memory after warm-up / peak / end | %.1f / %.1f / %.1f MiB (%+.1f%%) |\n",
                rss_start / 1048576.0, rss_peak / 1048576.0, rss_end / 1048576.0, 100 * growth);
  }
  int status = 0;
  if (run.stream.errors() + run.unary.errors() > 0) {
    std::fprintf(stderr, "load_tool: FAIL: errors under load\n");
    status = 1;
  }
  const double bound = absl::GetFlag(FLAGS_max_rss_growth);
  if (bound >= 0 && pid > 0 && growth > bound) {
    std::fprintf(stderr, "load_tool: FAIL: server memory grew %.1f%% (bound %.1f%%)\n",
                 100 * growth, 100 * bound);
    status = 1;
  }
  if (run.stream.count() == 0 || run.unary.count() == 0) {
    std::fprintf(stderr, "load_tool: FAIL: no calls completed\n");
    status = 1;
  }
  if (spawned) {
    const int code = spawned->Terminate(std::chrono::seconds(15));
    if (code != 0) {
      std::fprintf(stderr, "load_tool: FAIL: the server exited with %d\n", code);
      status = 1;
    }
  }
  return status;
}

}  // namespace
}  // namespace tif

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return tif::Main();
}
