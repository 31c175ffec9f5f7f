// swarm_scale_bench: what the trust filter costs and achieves as the swarm grows. For each swarm
// size N (drones flown by the proportional controller, which needs no peers, so the same flights
// serve every detector), it fits every drone's detector through the service core's fit path
// (FitSession + fit-and-commit on a 2-thread fit pool, the transport left out), then streams
// compromised and clean test flights through StreamFilter whole-swarm steps, and reports:
//   fit seconds for all N drones, memory per fitted drone, detection F1 on the compromised
//   flights and the false-alarm rate on the clean ones, the per-message cost, and one whole-swarm
//   step's latency (p50 / p99) and throughput, embedded (TrustCore::StreamStep in this process)
//   and over loopback gRPC (a TrustClient stream to a server on 127.0.0.1 over the same core).
//
//   build/bin/swarm_scale_bench --sizes 3,10,32,64 --episodes 100
//
// The real-time target (docs/benchmarks.md "Cost as N grows"): a 64-drone step (64 x 63 = 4,032
// messages) in at most 100 ms, sustained, i.e. >= 40k messages/s.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <future>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "bench/swarm_recording.h"
#include "client/trust_client.h"
#include "grpcpp/grpcpp.h"
#include "proto/convert.h"
#include "server/grpc_service.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "sim/compromise.h"
#include "sim/controller.h"
#include "sim/swarm_env.h"

ABSL_FLAG(std::string, sizes, "3,10,32,64", "swarm sizes");
ABSL_FLAG(int, episodes, 100, "clean baseline flights per size (dynamics)");
ABSL_FLAG(int, lof_episodes, 10, "clean baseline flights per size for LOF (its fit is O(n log n) "
          "in the baseline's messages)");
ABSL_FLAG(std::string, kinds, "dynamics,lof", "detectors: dynamics (the default), lof "
          "(the paper's comprehensive LOF)");
ABSL_FLAG(int, test_episodes, 2, "compromised test flights per size (offset, rate 0.2, bursts)");
ABSL_FLAG(int, clean_episodes, 5, "clean test flights per size (the clean false-alarm rate)");
ABSL_FLAG(double, seconds, 3.0, "seconds of streaming for each latency measurement");
ABSL_FLAG(int, max_lof_size, 32, "largest swarm the LOF rows are run for");

namespace tif {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// One recorded flight: every step's inboxes (inboxes[i] is drone i's).
using Flight = std::vector<std::vector<sim::Inbox>>;

std::vector<Flight> Record(const sim::SwarmConfig& config, int episodes, uint64_t seed,
                           const sim::CompromiseSpec* compromise) {
  std::unique_ptr<sim::Channel> channel;
  if (compromise != nullptr) channel = std::make_unique<sim::CompromisedChannel>(*compromise);
  auto env = *sim::SwarmEnv::Create(config, std::move(channel));
  const sim::ProportionalController controller;
  std::vector<Flight> out(episodes);
  std::vector<Eigen::VectorXd> actions(config.num_agents);
  for (int e = 0; e < episodes; ++e) {
    auto obs = *env->Reset(seed + e);
    for (int t = 0; t < config.max_steps; ++t) {
      std::vector<sim::Inbox> step;
      for (const auto& info : env->last_infos()) step.push_back(info.inbox);
      out[e].push_back(std::move(step));
      for (int i = 0; i < config.num_agents; ++i) actions[i] = controller.Act(i, obs[i]);
      obs = env->Step(actions)->observations;
    }
  }
  return out;
}

using bench::Broadcasts;
using bench::FrameOf;
using bench::RecordBroadcasts;

tif::v1::StreamFilterRequest StepRequest(const std::vector<sim::Inbox>& inboxes, int step) {
  tif::v1::StreamFilterRequest r;
  r.set_swarm("scale");
  r.set_reset(step == 0);
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) {
    std::vector<Eigen::VectorXd> payloads;
    for (const auto& m : inboxes[i].messages) payloads.push_back(m.payload);
    auto* af = r.add_frames();
    af->set_agent(absl::StrCat("drone_", i));
    *af->mutable_frame() = FrameOf(step, i, payloads);
  }
  return r;
}

struct Row {
  int n = 0;
  std::string kind;
  int episodes = 0;
  double fit_s = 0;
  double kib_per_agent = 0;
  double f1 = 0, fpr = 0;
  double us_per_message = 0;
  double embedded_p50 = 0, embedded_p99 = 0, loopback_p50 = 0, loopback_p99 = 0;
  double loopback_rate = 0;
};

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

// Streams `flights` through `step` until `seconds` have passed (at least one pass); the step
// latencies in ms and the messages per second.
template <typename StepFn>
std::pair<std::vector<double>, double> Stream(const std::vector<tif::v1::StreamFilterRequest>& steps,
                                              double seconds, int n, StepFn step) {
  std::vector<double> ms;
  int64_t messages = 0;
  const auto started = Clock::now();
  do {
    for (const auto& r : steps) {
      const auto t0 = Clock::now();
      step(r);
      ms.push_back(1000 * Since(t0));
      messages += static_cast<int64_t>(n) * (n - 1);
    }
  } while (Since(started) < seconds);
  return {ms, static_cast<double>(messages) / Since(started)};
}

absl::StatusOr<Row> Measure(int n, const std::string& kind) {
  Row row;
  row.n = n;
  row.kind = kind;
  const bool lof = kind == "lof";
  row.episodes = lof ? absl::GetFlag(FLAGS_lof_episodes) : absl::GetFlag(FLAGS_episodes);
  sim::SwarmConfig config;
  config.num_agents = n;
  const Broadcasts baseline = RecordBroadcasts(config, row.episodes, 200000);
  server::Limits limits;
  limits.max_baseline_vectors = 4'000'000;
  server::TrustCore core(limits);
  server::WorkPool pool(2, n);
  server::ServiceCore service(&core, &pool);
  tif::v1::DetectorSpec spec = client::SwarmDetectorSpec();
  if (lof) {
    spec.set_kind("lof");
    spec.set_feature_configuration("comprehensive");
  }
  // Fit every drone, two at a time on the fit pool: the session is built from the recording in
  // the task (what the service does with the uploaded frames), then fitted and installed.
  const auto fit_started = Clock::now();
  std::vector<std::promise<absl::Status>> done(n);
  for (int i = 0; i < n; ++i) {
    auto submitted = service.SubmitFit([&, i] {
      server::FitSession session(core.limits());
      tif::v1::FitRequest header;
      header.mutable_header()->set_swarm("scale");
      header.mutable_header()->set_agent(absl::StrCat("drone_", i));
      *header.mutable_header()->mutable_spec() = spec;
      absl::Status s = session.Add(header);
      for (size_t e = 0; s.ok() && e < baseline.size(); ++e) {
        for (size_t t = 0; s.ok() && t < baseline[e].size(); ++t) {
          tif::v1::FitRequest r;
          r.mutable_frame()->set_episode(static_cast<uint32_t>(e));
          *r.mutable_frame()->mutable_frame() = FrameOf(static_cast<int64_t>(t), i, baseline[e][t]);
          s = session.Add(r);
        }
      }
      server::CallContext in_process{server::Caller{}};
      if (s.ok()) s = service.FitAndCommit(in_process, session).status();
      done[i].set_value(s);
    });
    if (!submitted.ok()) return submitted;
  }
  for (auto& d : done) {
    if (auto s = d.get_future().get(); !s.ok()) return s;
  }
  row.fit_s = Since(fit_started);
  size_t bytes = 0;
  for (int i = 0; i < n; ++i) bytes += (*core.Model("scale", absl::StrCat("drone_", i)))->MemoryBytes();
  row.kib_per_agent = static_cast<double>(bytes) / n / 1024;

  // Detection: compromised flights (labels from the channel) and one clean flight.
  sim::CompromiseSpec compromise;
  compromise.type = sim::CompromiseType::kOffset;
  compromise.rate = 0.2;
  compromise.process = sim::CompromiseProcess::kBursts;
  const auto attacked = Record(config, absl::GetFlag(FLAGS_test_episodes), 700000, &compromise);
  const auto clean = Record(config, absl::GetFlag(FLAGS_clean_episodes), 800000, nullptr);
  int64_t tp = 0, fp = 0, fn = 0, clean_flagged = 0, clean_messages = 0;
  std::vector<tif::v1::StreamFilterRequest> timed;
  for (const auto* flights : {&attacked, &clean}) {
    for (const Flight& flight : *flights) {
      for (int t = 0; t < static_cast<int>(flight.size()); ++t) {
        auto request = StepRequest(flight[t], t);
        auto response = core.StreamStep(request);
        if (!response.ok()) return response.status();
        for (int i = 0; i < n; ++i) {
          for (const auto& v : response->results(i).verdicts()) {
            const bool bad = flight[t][i].messages[v.sender()].compromised;
            const bool flagged = !v.trusted();
            if (flights == &clean) {
              ++clean_messages;
              clean_flagged += flagged;
            } else {
              tp += bad && flagged;
              fp += !bad && flagged;
              fn += bad && !flagged;
            }
          }
        }
        if (flights == &attacked && timed.size() < flight.size()) timed.push_back(std::move(request));
      }
    }
  }
  row.f1 = tp == 0 ? 0 : 2.0 * tp / (2.0 * tp + fp + fn);
  row.fpr = clean_messages == 0 ? 0 : static_cast<double>(clean_flagged) / clean_messages;

  // Real time, embedded: the core's StreamStep on the first compromised flight, repeated.
  const double seconds = absl::GetFlag(FLAGS_seconds);
  auto [embedded_ms, embedded_rate] = Stream(timed, seconds, n, [&](const auto& r) {
    (void)core.StreamStep(r);
  });
  row.embedded_p50 = Percentile(embedded_ms, 0.5);
  row.embedded_p99 = Percentile(embedded_ms, 0.99);
  row.us_per_message = 1e6 / embedded_rate;
  if (!lof) {
    // Over loopback gRPC: the same steps through a TrustClient stream.
    server::TrustGrpcService grpc_service(&service);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.SetMaxReceiveMessageSize(64 << 20);
    builder.RegisterService(&grpc_service);
    auto server = builder.BuildAndStart();
    client::TrustClient client(absl::StrCat("127.0.0.1:", port));
    auto stream = client.OpenStream("scale");
    absl::Status failed;
    auto [loopback_ms, loopback_rate] = Stream(timed, seconds, n, [&](const auto& r) {
      auto answer = stream->Step(r);
      if (!answer.ok()) failed = answer.status();
    });
    (void)stream->Close();
    server->Shutdown();
    if (!failed.ok()) return failed;
    row.loopback_p50 = Percentile(loopback_ms, 0.5);
    row.loopback_p99 = Percentile(loopback_ms, 0.99);
    row.loopback_rate = loopback_rate;
  }
  return row;
}

int Run() {
  std::vector<int> sizes;
  for (absl::string_view s : absl::StrSplit(absl::GetFlag(FLAGS_sizes), ',')) {
    int n = 0;
    if (!absl::SimpleAtoi(s, &n) || n < 2 || n > 64) {
      std::fprintf(stderr, "swarm_scale_bench: --sizes: '%s' is not a swarm size in 2..64\n",
                   std::string(s).c_str());
      return 1;
    }
    sizes.push_back(n);
  }
  std::vector<Row> rows;
  for (int n : sizes) {
    for (absl::string_view kind : absl::StrSplit(absl::GetFlag(FLAGS_kinds), ',')) {
      if (kind == "lof" && n > absl::GetFlag(FLAGS_max_lof_size)) continue;
      std::fprintf(stderr, "swarm_scale_bench: N = %d, %s ...\n", n, std::string(kind).c_str());
      auto row = Measure(n, std::string(kind));
      if (!row.ok()) {
        std::fprintf(stderr, "swarm_scale_bench: N = %d, %s: %s\n", n, std::string(kind).c_str(),
                     row.status().ToString().c_str());
        return 1;
      }
      rows.push_back(*row);
      std::fprintf(stderr, "  fit %.1f s, F1 %.3f, clean FPR %.2f%%, %.2f us/message\n",
                   row->fit_s, row->f1, 100 * row->fpr, row->us_per_message);
    }
  }
  std::printf("| N | detector | baseline flights | fit, all N drones | memory per drone | F1 "
              "(offset bursts 0.2) | clean FPR | us per message | step p50 / p99, embedded | "
              "step p50 / p99, loopback gRPC | messages/s, loopback |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    std::printf("| %d | %s | %d | %.1f s | %.0f KiB | %.3f | %.2f%% | %.2f | %.2f / %.2f ms | ",
                r.n, r.kind == "lof" ? "LOF comprehensive" : "dynamics (default)", r.episodes,
                r.fit_s, r.kib_per_agent, r.f1, 100 * r.fpr, r.us_per_message, r.embedded_p50,
                r.embedded_p99);
    if (r.loopback_rate > 0) {
      std::printf("%.2f / %.2f ms | %.0f |\n", r.loopback_p50, r.loopback_p99, r.loopback_rate);
    } else {
      std::printf("- | - |\n");
    }
  }
  return 0;
}

}  // namespace
}  // namespace tif

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return tif::Run();
}
