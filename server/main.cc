// tif-server: the TIF trust service. The only file of the server that reads flags
// (docs/design.md, "Conventions").
//
//   tif-server --grpc_port 50051 --data_dir /var/lib/tif
//
// Start-up: every persisted detector is restored before any port accepts a connection, so a
// client that reaches the server finds it whole (health SERVING from the first call). The
// service itself is composed by server/service_host.h, as the embedded server is. A port
// that is taken (by another tif-server too: no SO_REUSEPORT) is a clear exit 1. SIGTERM/SIGINT
// (blocked in every thread and taken by sigwait in main, so no handler runs in signal
// context): health goes NOT_SERVING, in-flight calls get --shutdown_grace_s to finish, the
// process exits 0.
#include <pthread.h>
#include <signal.h>

#include <csignal>
#include <cstdio>
#include <memory>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/file_io.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "prometheus/registry.h"
#include "server/auth.h"
#include "server/call_tracker.h"
#include "server/detector_store.h"
#include "server/http_server.h"
#include "server/metrics.h"
#include "server/metrics_http.h"
#include "server/rest_service.h"
#include "server/service_host.h"
#include "server/tls.h"

ABSL_FLAG(std::string, host, "127.0.0.1", "address to listen on (0.0.0.0 in a container)");
ABSL_FLAG(int, grpc_port, 50051, "gRPC port (0: pick a free one and print it)");
ABSL_FLAG(int, http_port, 8080, "REST/JSON port (0: pick a free one, -1: no REST)");
ABSL_FLAG(int, metrics_port, 9464, "Prometheus /metrics port (-1: none)");
ABSL_FLAG(std::string, data_dir, "", "where fitted detectors persist; empty: in memory only");
ABSL_FLAG(int, fit_threads, 2, "threads of the fit pool");
ABSL_FLAG(int, max_queued_fits, 64, "fits waiting for the pool before Fit is refused");
ABSL_FLAG(int, max_agents, 10000, "fitted agents the server hosts at most");
ABSL_FLAG(int64_t, max_baseline_vectors, 2'000'000, "message vectors in one Fit at most");
ABSL_FLAG(int, max_message_values, 1024, "values in one message at most");
ABSL_FLAG(int, max_senders, 256, "messages in one frame at most");
ABSL_FLAG(int, max_receive_mb, 64, "largest gRPC message or REST body accepted, MiB");
ABSL_FLAG(std::string, auth_token_file, "",
          "per-swarm bearer tokens, one 'swarm token' a line ('*' for every swarm); empty: none");
ABSL_FLAG(std::string, tls_cert, "", "PEM server certificate: gRPC and REST speak TLS only");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert");
ABSL_FLAG(std::string, tls_client_ca, "", "PEM CA: require client certificates (mutual TLS)");
ABSL_FLAG(int, max_streams_per_client, 64,
          "open Fit and StreamFilter streams per client (bearer token, else IP); 0: no limit");
ABSL_FLAG(bool, enable_reflection, false, "serve gRPC server reflection");
ABSL_FLAG(double, shutdown_grace_s, 5.0, "seconds in-flight calls get on shutdown");

namespace tif::server {
namespace {

int Fail(const std::string& what, const absl::Status& status) {
  std::fprintf(stderr, "tif-server: %s%s\n", what.c_str(), status.ToString().c_str());
  return 1;
}

// Blocks SIGTERM and SIGINT before any thread starts, so that every thread inherits the mask
// and only the sigwait in main receives them.
sigset_t BlockStopSignals() {
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  return stop_signals;
}

Limits LimitsFromFlags() {
  Limits limits;
  limits.max_agents = absl::GetFlag(FLAGS_max_agents);
  limits.max_baseline_vectors = absl::GetFlag(FLAGS_max_baseline_vectors);
  limits.max_message_values = absl::GetFlag(FLAGS_max_message_values);
  limits.max_senders = absl::GetFlag(FLAGS_max_senders);
  return limits;
}

// The bearer-token policy of --auth_token_file into `policy` (null without the flag), its
// failures counted by `metrics`.
absl::StatusOr<AuthGate> AuthFromFlags(ServiceMetrics& metrics,
                                       std::unique_ptr<AuthPolicy>& policy) {
  AuthGate auth;
  const std::string file = absl::GetFlag(FLAGS_auth_token_file);
  if (file.empty()) return auth;
  auto text = tif::ReadFile(file);
  if (!text.ok()) return text.status();
  auto parsed = AuthPolicy::Parse(*text);
  if (!parsed.ok()) return parsed.status();
  policy = std::make_unique<AuthPolicy>(*std::move(parsed));
  auth.policy = policy.get();
  auth.on_failure = [&metrics](const absl::Status& s) { metrics.AuthFailed(s); };
  std::printf("tif-server: bearer-token auth on, %d tokens\n", policy->num_tokens());
  return auth;
}

void PrintRestore(const RestoreSummary& restored, const std::string& data_dir) {
  for (const auto& skipped : restored.skipped) {
    std::fprintf(stderr, "tif-server: skipped a stored detector: %s\n", skipped.c_str());
  }
  for (const auto& refused : restored.refused) {
    std::fprintf(stderr, "tif-server: cannot restore %s\n", refused.c_str());
  }
  std::printf("tif-server: restored %zu detectors from %s (%zu skipped)\n", restored.loaded,
              data_dir.c_str(), restored.skipped.size());
}

RestOptions RestOptionsFromFlags(const TlsOptions& tls, ServiceMetrics& metrics) {
  RestOptions options;
  options.max_body_bytes = static_cast<size_t>(absl::GetFlag(FLAGS_max_receive_mb)) << 20;
  options.tls_cert_file = tls.cert_file;
  options.tls_key_file = tls.key_file;
  options.tls_client_ca_file = tls.client_ca_file;
  options.on_answer = [&metrics](const std::string& route, int status, double seconds) {
    metrics.HttpHandled(route, status, seconds);
  };
  return options;
}

// Health goes NOT_SERVING, REST stops, calls in flight get the grace period, then the gRPC
// server stops. Idle client connections do not hold the stop (gRPC's Shutdown(deadline) would
// wait the whole deadline for them): once no call is in flight, or the grace is over, the server
// shuts down at once, cancelling whatever is still running.
void Stop(ServiceHost& host, RestServer& rest, CallTracker& calls) {
  host.server().GetHealthCheckService()->SetServingStatus(false);
  rest.set_serving(false);
  rest.Stop();
  const auto grace = std::chrono::milliseconds(
      static_cast<int64_t>(1000 * absl::GetFlag(FLAGS_shutdown_grace_s)));
  if (!calls.WaitIdle(std::chrono::steady_clock::now() + grace)) {
    std::printf("tif-server: %d calls still in flight after the grace period; cancelling them\n",
                calls.in_flight());
    std::fflush(stdout);
  }
  host.Shutdown(std::chrono::system_clock::now());
}

// REST over the started service, SERVING until a stop signal, then the stop.
int ServeUntilStopped(ServiceHost& host, RestOptions rest_options, CallTracker& calls,
                      const sigset_t& stop_signals) {
  const std::string host_name = absl::GetFlag(FLAGS_host);
  RestServer rest(&host.service(), std::move(rest_options));
  if (absl::GetFlag(FLAGS_http_port) >= 0) {
    auto http_port = rest.Start(host_name, absl::GetFlag(FLAGS_http_port));
    if (!http_port.ok()) return Fail("", http_port.status());
    std::printf("tif-server: listening on %s:%d (REST)\n", host_name.c_str(), *http_port);
  }
  std::fflush(stdout);
  host.server().GetHealthCheckService()->SetServingStatus(true);
  rest.set_serving(true);
  std::printf("tif-server: serving\n");
  std::fflush(stdout);

  int signal = 0;
  while (sigwait(&stop_signals, &signal) != 0) {
  }
  std::printf("tif-server: shutting down (%s)\n", signal == SIGTERM ? "SIGTERM" : "SIGINT");
  std::fflush(stdout);
  Stop(host, rest, calls);
  return 0;
}

// Everything after the flags and the signal mask: returns the process's exit code.
int Serve(const sigset_t& stop_signals) {
  const std::string host_name = absl::GetFlag(FLAGS_host);
  auto registry = std::make_shared<prometheus::Registry>();
  ServiceMetrics metrics(registry);
  std::unique_ptr<HttpServer> metrics_http = MetricsHttpServer(registry);
  if (absl::GetFlag(FLAGS_metrics_port) >= 0) {
    auto port = metrics_http->Start(host_name, absl::GetFlag(FLAGS_metrics_port));
    if (!port.ok()) return Fail("metrics: ", port.status());
    std::printf("tif-server: metrics on %s:%d/metrics\n", host_name.c_str(), *port);
  }
  // A write past a file-size limit (or a full quota) must fail with EFBIG and be reported by
  // Fit, not kill the server.
  std::signal(SIGXFSZ, SIG_IGN);
  const std::string data_dir = absl::GetFlag(FLAGS_data_dir);
  std::unique_ptr<DetectorStore> store;
  if (!data_dir.empty()) store = std::make_unique<DetectorStore>(data_dir);
  std::unique_ptr<AuthPolicy> policy;
  auto auth = AuthFromFlags(metrics, policy);
  if (!auth.ok()) return Fail("--auth_token_file: ", auth.status());
  const TlsOptions tls{absl::GetFlag(FLAGS_tls_cert), absl::GetFlag(FLAGS_tls_key),
                       absl::GetFlag(FLAGS_tls_client_ca)};
  auto credentials = MakeServerCredentials(tls);
  if (!credentials.ok()) return Fail("TLS: ", credentials.status());

  CallTracker calls;  // outlives the server: its interceptors report to it until the last call
  ServiceHostOptions options;
  options.limits = LimitsFromFlags();
  options.fit_threads = absl::GetFlag(FLAGS_fit_threads);
  options.max_queued_fits = absl::GetFlag(FLAGS_max_queued_fits);
  options.max_streams_per_client = absl::GetFlag(FLAGS_max_streams_per_client);
  options.store = store.get();
  options.auth = *auth;
  options.observer = &metrics;
  options.address = absl::StrCat(host_name, ":", absl::GetFlag(FLAGS_grpc_port));
  options.credentials = *credentials;
  options.max_receive_bytes = absl::GetFlag(FLAGS_max_receive_mb) << 20;
  options.health_service = true;
  options.interceptors.push_back(calls.InterceptorFactory());
  options.interceptors.push_back(metrics.InterceptorFactory());
  if (absl::GetFlag(FLAGS_enable_reflection)) grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  auto host = ServiceHost::Start(std::move(options));
  if (!host.ok()) return Fail("", host.status());
  if (store) PrintRestore((*host)->restored(), data_dir);
  std::printf("tif-server: listening on %s:%d (gRPC%s)\n", host_name.c_str(), (*host)->port(),
              tls.enabled() ? (tls.client_ca_file.empty() ? ", TLS" : ", mutual TLS") : "");
  const int code =
      ServeUntilStopped(**host, RestOptionsFromFlags(tls, metrics), calls, stop_signals);
  host->reset();  // fits still queued finish (and are stored) while the service exists
  if (code == 0) std::printf("tif-server: stopped\n");
  return code;
}

}  // namespace
}  // namespace tif::server

int main(int argc, char** argv) {
  const sigset_t stop_signals = tif::server::BlockStopSignals();
  absl::SetProgramUsageMessage("tif-server [flags]: the TIF trust service (gRPC)");
  absl::ParseCommandLine(argc, argv);
  return tif::server::Serve(stop_signals);
}
