// rest_health_bench: does REST work delay the cheap routes? While --clients clients post REST
// streamSteps of a --drones-drone swarm in flight (one swarm each, so that they do not wait for
// one another's locks), a prober asks /healthz (on the REST server) and /metrics (on its own
// server, as tif-server has it) in turn, and their latencies are measured. The server is the
// production REST adapter over the service core, in this process on 127.0.0.1, with real TCP
// connections; detectors are the service's default, fitted from clean flights of the
// proportional controller.
//
//   build/bin/rest_health_bench [--drones 64] [--clients 8] [--seconds 10] [--repetitions 5]
//
// Prints one row per repetition (p50 / p99 / max of /healthz and /metrics, the steps' p50 and
// rate) and the medians over the repetitions.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "bench/swarm_recording.h"
#include "client/trust_client.h"
#include "google/protobuf/util/json_util.h"
#include "prometheus/registry.h"
#include "server/http_server.h"
#include "server/metrics.h"
#include "server/metrics_http.h"
#include "server/rest_service.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
// Last: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen headers included after it.
#include "httplib.h"

ABSL_FLAG(int, drones, 64, "swarm size");
ABSL_FLAG(int, clients, 8, "clients posting whole-swarm steps, one swarm each");
ABSL_FLAG(int, baseline_flights, 10, "clean flights each detector is fitted from");
ABSL_FLAG(double, seconds, 10, "measured seconds per repetition");
ABSL_FLAG(int, repetitions, 5, "repetitions (medians are reported)");
ABSL_FLAG(int, probe_gap_ms, 2, "pause between two probes");
ABSL_FLAG(int, work_threads, tif::server::RestOptions{}.work_threads, "REST worker threads (0: one per core)");
ABSL_FLAG(int, work_nice, tif::server::RestOptions{}.work_nice,
          "how much lower the REST workers' priority is than the loop's (nice levels)");

namespace tif {
namespace {

using Clock = std::chrono::steady_clock;

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

double Median(std::vector<double> v) { return Percentile(std::move(v), 0.5); }

// Fits every drone of swarm "s0" through the core's fit path, two at a time, then installs the
// same models as swarms s1.. (one per client).
absl::Status FitSwarms(server::TrustCore& core, server::ServiceCore& service, int drones,
                       int swarms) {
  sim::SwarmConfig config;
  config.num_agents = drones;
  const bench::Broadcasts baseline =
      bench::RecordBroadcasts(config, absl::GetFlag(FLAGS_baseline_flights), 300000);
  auto fit = [&](int first) -> absl::Status {
    for (int i = first; i < drones; i += 2) {
      server::FitSession session(core.limits());
      tif::v1::FitRequest header;
      header.mutable_header()->set_swarm("s0");
      header.mutable_header()->set_agent(absl::StrCat("drone_", i));
      *header.mutable_header()->mutable_spec() = client::SwarmDetectorSpec();
      absl::Status s = session.Add(header);
      for (size_t e = 0; s.ok() && e < baseline.size(); ++e) {
        for (size_t t = 0; s.ok() && t < baseline[e].size(); ++t) {
          tif::v1::FitRequest r;
          r.mutable_frame()->set_episode(static_cast<uint32_t>(e));
          *r.mutable_frame()->mutable_frame() =
              bench::FrameOf(static_cast<int64_t>(t), i, baseline[e][t]);
          s = session.Add(r);
        }
      }
      server::CallContext call{server::Caller{}};
      if (s.ok()) s = service.FitAndCommit(call, session).status();
      if (!s.ok()) return s;
    }
    return absl::OkStatus();
  };
  auto other = std::async(std::launch::async, fit, 1);
  const absl::Status first = fit(0);
  const absl::Status second = other.get();
  if (!first.ok() || !second.ok()) return first.ok() ? second : first;
  for (int s = 1; s < swarms; ++s) {
    for (int i = 0; i < drones; ++i) {
      const std::string agent = absl::StrCat("drone_", i);
      auto installed = core.Install(absl::StrCat("s", s), agent, *core.Model("s0", agent), 0);
      if (!installed.ok()) return installed.status();
    }
  }
  return absl::OkStatus();
}

// The JSON bodies of one clean flight's whole-swarm steps (the first resets the agents).
std::vector<std::string> StepBodies(int drones) {
  sim::SwarmConfig config;
  config.num_agents = drones;
  const bench::Broadcasts flight = bench::RecordBroadcasts(config, 1, 900000);
  std::vector<std::string> bodies;
  for (size_t t = 0; t < flight[0].size(); ++t) {
    tif::v1::StreamFilterRequest r;
    r.set_reset(t == 0);
    for (int i = 0; i < drones; ++i) {
      auto* af = r.add_frames();
      af->set_agent(absl::StrCat("drone_", i));
      *af->mutable_frame() = bench::FrameOf(static_cast<int64_t>(t), i, flight[0][t]);
    }
    std::string json;
    (void)google::protobuf::util::MessageToJsonString(r, &json);
    bodies.push_back(std::move(json));
  }
  return bodies;
}

struct Window {
  std::vector<double> health_ms, metrics_ms, step_ms;
  int64_t errors = 0;
  double seconds = 0;
};

// One measured window: the clients step their swarms while the prober asks both cheap routes.
Window Measure(int rest_port, int metrics_port, const std::vector<std::string>& bodies, int clients,
               double seconds) {
  Window w;
  std::atomic<bool> stop{false};
  std::atomic<int64_t> errors{0};
  std::vector<std::vector<double>> step_ms(clients);
  std::vector<std::thread> steppers;
  for (int c = 0; c < clients; ++c) {
    steppers.emplace_back([&, c] {
      httplib::Client http("127.0.0.1", rest_port);
      const std::string path = absl::StrCat("/v1/swarms/s", c, ":streamStep");
      // Clients start at different steps of the flight; each wraps to a reset.
      for (size_t t = 0; !stop.load(); t = (t + 1) % bodies.size()) {
        const auto t0 = Clock::now();
        auto res = http.Post(path, bodies[t], "application/json");
        if (!res || res->status != 200) ++errors;
        step_ms[c].push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
    });
  }
  httplib::Client health("127.0.0.1", rest_port), metrics("127.0.0.1", metrics_port);
  const auto started = Clock::now();
  const auto until =
      started + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  for (int i = 0; Clock::now() < until; ++i) {
    httplib::Client& client = i % 2 == 0 ? health : metrics;
    const auto t0 = Clock::now();
    auto res = client.Get(i % 2 == 0 ? "/healthz" : "/metrics");
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    if (!res || res->status != 200) ++errors;
    (i % 2 == 0 ? w.health_ms : w.metrics_ms).push_back(ms);
    std::this_thread::sleep_for(std::chrono::milliseconds(absl::GetFlag(FLAGS_probe_gap_ms)));
  }
  w.seconds = std::chrono::duration<double>(Clock::now() - started).count();
  stop = true;
  for (auto& s : steppers) s.join();
  for (const auto& ms : step_ms) w.step_ms.insert(w.step_ms.end(), ms.begin(), ms.end());
  w.errors = errors.load();
  return w;
}

int Run() {
  const int drones = absl::GetFlag(FLAGS_drones);
  const int clients = absl::GetFlag(FLAGS_clients);
  server::Limits limits;
  limits.max_agents = drones * clients;
  limits.max_baseline_vectors = 4'000'000;
  server::TrustCore core(limits);
  server::WorkPool fit_pool(2, 4);
  server::ServiceCore service(&core, &fit_pool);
  std::fprintf(stderr, "rest_health_bench: fitting %d drones ...\n", drones);
  if (auto s = FitSwarms(core, service, drones, clients); !s.ok()) {
    std::fprintf(stderr, "rest_health_bench: %s\n", s.ToString().c_str());
    return 1;
  }
  const std::vector<std::string> bodies = StepBodies(drones);
  std::fprintf(stderr, "rest_health_bench: %zu steps of %zu KiB bodies\n", bodies.size(),
               bodies[0].size() / 1024);

  // As tif-server composes them: REST with its answers counted, /metrics on its own server.
  auto registry = std::make_shared<prometheus::Registry>();
  server::ServiceMetrics metrics(registry);
  core.set_observer(&metrics);
  server::RestOptions options;
  options.work_threads = absl::GetFlag(FLAGS_work_threads);
  options.work_nice = absl::GetFlag(FLAGS_work_nice);
  options.on_answer = [&metrics](const std::string& route, int status, double seconds) {
    metrics.HttpHandled(route, status, seconds);
  };
  server::RestServer rest(&service, options);
  auto rest_port = rest.Start("127.0.0.1", 0);
  const std::unique_ptr<server::HttpServer> metrics_http = server::MetricsHttpServer(registry);
  auto metrics_port = metrics_http->Start("127.0.0.1", 0);
  if (!rest_port.ok() || !metrics_port.ok()) {
    std::fprintf(stderr, "rest_health_bench: cannot listen\n");
    return 1;
  }
  rest.set_serving(true);

  const Window idle = Measure(*rest_port, *metrics_port, bodies, 0, 2);
  std::printf(
      "| run | /healthz p50 / p99 / max ms | /metrics p50 / p99 / max ms | step p50 ms | "
      "steps/s | errors |\n|---|---|---|---|---|---|\n");
  auto row = [](const std::string& name, const Window& w) {
    std::printf("| %s | %.2f / %.2f / %.2f | %.2f / %.2f / %.2f | %.1f | %.1f | %lld |\n",
                name.c_str(), Percentile(w.health_ms, 0.5), Percentile(w.health_ms, 0.99),
                Percentile(w.health_ms, 1.0), Percentile(w.metrics_ms, 0.5),
                Percentile(w.metrics_ms, 0.99), Percentile(w.metrics_ms, 1.0),
                Percentile(w.step_ms, 0.5), w.step_ms.size() / w.seconds,
                static_cast<long long>(w.errors));
  };
  row("idle (no steps)", idle);
  (void)Measure(*rest_port, *metrics_port, bodies, clients, 1);  // warm-up
  std::vector<double> health_p99, metrics_p99;
  int64_t errors = 0;
  for (int r = 0; r < absl::GetFlag(FLAGS_repetitions); ++r) {
    const Window w =
        Measure(*rest_port, *metrics_port, bodies, clients, absl::GetFlag(FLAGS_seconds));
    row(absl::StrCat(clients, " x ", drones, "-drone steps, #", r + 1), w);
    health_p99.push_back(Percentile(w.health_ms, 0.99));
    metrics_p99.push_back(Percentile(w.metrics_ms, 0.99));
    errors += w.errors;
  }
  std::printf("\nmedian p99 over %zu repetitions: /healthz %.2f ms, /metrics %.2f ms\n",
              health_p99.size(), Median(health_p99), Median(metrics_p99));
  rest.Stop();
  metrics_http->Stop();
  return errors == 0 ? 0 : 1;
}

}  // namespace
}  // namespace tif

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return tif::Run();
}
