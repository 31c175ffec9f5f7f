// tif-server: the TIF trust service. The only place that reads flags (DESIGN.md).
//
//   tif-server --grpc_port 50051 --data_dir /var/lib/tif
//
// Start-up: every persisted detector is restored before any port accepts a connection, so a
// client that reaches the server finds it whole (health SERVING from the first call). A port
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
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "common/file_io.h"
#include "server/auth.h"
#include "server/call_tracker.h"
#include "server/detector_store.h"
#include "server/grpc_service.h"
#include "prometheus/registry.h"
#include "prometheus/text_serializer.h"
#include "server/http_server.h"
#include "server/metrics.h"
#include "server/rest_service.h"
#include "server/tls.h"
#include "server/trust_core.h"
#include "server/work_pool.h"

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

int main(int argc, char** argv) {
  // Before any thread starts, so that every thread inherits the mask and only sigwait below
  // receives the stop signals.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  absl::SetProgramUsageMessage("tif-server [flags]: the TIF trust service (gRPC)");
  absl::ParseCommandLine(argc, argv);
  using namespace tif::server;

  Limits limits;
  limits.max_agents = absl::GetFlag(FLAGS_max_agents);
  limits.max_baseline_vectors = absl::GetFlag(FLAGS_max_baseline_vectors);
  limits.max_message_values = absl::GetFlag(FLAGS_max_message_values);
  limits.max_senders = absl::GetFlag(FLAGS_max_senders);
  TrustCore core(limits);
  auto registry = std::make_shared<prometheus::Registry>();
  ServiceMetrics metrics(registry);
  core.set_observer(&metrics);
  // /metrics on the same event-driven HTTP server as REST: idle scrapers cost no thread.
  HttpServer metrics_http({}, [registry](const HttpRequest& req, HttpResponder respond) {
    HttpResponse res;
    if (req.method != "GET" || req.path != "/metrics") {
      res.status = 404;
      res.content_type = "text/plain";
      res.body = "only GET /metrics is served here\n";
    } else {
      res.content_type = "text/plain; version=0.0.4";
      res.body = prometheus::TextSerializer().Serialize(registry->Collect());
    }
    respond(std::move(res));
  });
  if (absl::GetFlag(FLAGS_metrics_port) >= 0) {
    auto metrics_port = metrics_http.Start(absl::GetFlag(FLAGS_host), absl::GetFlag(FLAGS_metrics_port));
    if (!metrics_port.ok()) {
      std::fprintf(stderr, "tif-server: metrics: %s\n", metrics_port.status().ToString().c_str());
      return 1;
    }
    std::printf("tif-server: metrics on %s:%d/metrics\n", absl::GetFlag(FLAGS_host).c_str(),
                *metrics_port);
  }
  // Owned by pointer so that it drains (its tasks use the service) before the service goes.
  auto fit_pool = std::make_unique<WorkPool>(absl::GetFlag(FLAGS_fit_threads),
                                             absl::GetFlag(FLAGS_max_queued_fits));

  // A write past a file-size limit (or a full quota) must fail with EFBIG and be reported by
  // Fit, not kill the server.
  std::signal(SIGXFSZ, SIG_IGN);
  std::unique_ptr<DetectorStore> store;
  const std::string data_dir = absl::GetFlag(FLAGS_data_dir);
  if (!data_dir.empty()) store = std::make_unique<DetectorStore>(data_dir);
  AuthGate auth;
  std::unique_ptr<AuthPolicy> policy;
  if (!absl::GetFlag(FLAGS_auth_token_file).empty()) {
    auto text = tif::ReadFile(absl::GetFlag(FLAGS_auth_token_file));
    if (!text.ok()) {
      std::fprintf(stderr, "tif-server: --auth_token_file: %s\n", text.status().ToString().c_str());
      return 1;
    }
    auto parsed = AuthPolicy::Parse(*text);
    if (!parsed.ok()) {
      std::fprintf(stderr, "tif-server: --auth_token_file: %s\n",
                   parsed.status().ToString().c_str());
      return 1;
    }
    policy = std::make_unique<AuthPolicy>(*std::move(parsed));
    auth.policy = policy.get();
    auth.on_failure = [&metrics](const absl::Status& s) { metrics.AuthFailed(s); };
    std::printf("tif-server: bearer-token auth on, %d tokens\n", policy->num_tokens());
  }
  ServiceCore service(&core, fit_pool.get(), store.get(), auth,
                      absl::GetFlag(FLAGS_max_streams_per_client));
  TrustGrpcService grpc_service(&service);
  if (store) {
    const RestoreReport report = store->LoadAll();
    for (const auto& skipped : report.skipped) {
      std::fprintf(stderr, "tif-server: skipped a stored detector: %s\n", skipped.c_str());
    }
    for (const auto& d : report.detectors) {
      auto installed =
          core.Install(d.swarm, d.agent, d.model, d.fit_seconds, d.generation, d.episodes);
      if (!installed.ok()) {
        std::fprintf(stderr, "tif-server: cannot restore %s/%s: %s\n", d.swarm.c_str(),
                     d.agent.c_str(), installed.status().ToString().c_str());
      }
    }
    std::printf("tif-server: restored %zu detectors from %s (%zu skipped)\n",
                report.detectors.size(), data_dir.c_str(), report.skipped.size());
  }

  grpc::EnableDefaultHealthCheckService(true);
  if (absl::GetFlag(FLAGS_enable_reflection)) grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  const std::string address =
      absl::StrCat(absl::GetFlag(FLAGS_host), ":", absl::GetFlag(FLAGS_grpc_port));
  TlsOptions tls{absl::GetFlag(FLAGS_tls_cert), absl::GetFlag(FLAGS_tls_key),
                 absl::GetFlag(FLAGS_tls_client_ca)};
  auto credentials = MakeServerCredentials(tls);
  if (!credentials.ok()) {
    std::fprintf(stderr, "tif-server: TLS: %s\n", credentials.status().ToString().c_str());
    return 1;
  }
  builder.AddListeningPort(address, *credentials, &port);
  // A second server on the same port must fail to start, not share the port's connections.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.SetMaxReceiveMessageSize(absl::GetFlag(FLAGS_max_receive_mb) << 20);
  builder.RegisterService(&grpc_service);
  CallTracker calls;  // outlives the server: its interceptors report to it until the last call
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(calls.InterceptorFactory());
  interceptors.push_back(metrics.InterceptorFactory());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    std::fprintf(stderr, "tif-server: cannot listen on %s\n", address.c_str());
    return 1;
  }
  auto* health = server->GetHealthCheckService();
  std::printf("tif-server: listening on %s:%d (gRPC%s)\n", absl::GetFlag(FLAGS_host).c_str(), port,
              tls.enabled() ? (tls.client_ca_file.empty() ? ", TLS" : ", mutual TLS") : "");
  RestOptions rest_options;
  rest_options.max_body_bytes = static_cast<size_t>(absl::GetFlag(FLAGS_max_receive_mb)) << 20;
  rest_options.tls_cert_file = tls.cert_file;
  rest_options.tls_key_file = tls.key_file;
  rest_options.tls_client_ca_file = tls.client_ca_file;
  rest_options.on_answer = [&metrics](const std::string& route, int status, double seconds) {
    metrics.HttpHandled(route, status, seconds);
  };
  RestServer rest(&service, rest_options);
  if (absl::GetFlag(FLAGS_http_port) >= 0) {
    auto http_port = rest.Start(absl::GetFlag(FLAGS_host), absl::GetFlag(FLAGS_http_port));
    if (!http_port.ok()) {
      std::fprintf(stderr, "tif-server: %s\n", http_port.status().ToString().c_str());
      return 1;
    }
    std::printf("tif-server: listening on %s:%d (REST)\n", absl::GetFlag(FLAGS_host).c_str(),
                *http_port);
  }
  std::fflush(stdout);

  health->SetServingStatus(true);
  rest.set_serving(true);
  std::printf("tif-server: serving\n");
  std::fflush(stdout);

  int signal = 0;
  while (sigwait(&stop_signals, &signal) != 0) {
  }

  std::printf("tif-server: shutting down (%s)\n", signal == SIGTERM ? "SIGTERM" : "SIGINT");
  std::fflush(stdout);
  health->SetServingStatus(false);
  rest.set_serving(false);
  rest.Stop();
  // Calls in flight get the grace period; idle client connections do not hold the stop (gRPC's
  // Shutdown(deadline) would wait the whole deadline for them), so once no call is in flight,
  // or the grace is over, the server shuts down at once, cancelling whatever is still running.
  const auto grace = std::chrono::milliseconds(
      static_cast<int64_t>(1000 * absl::GetFlag(FLAGS_shutdown_grace_s)));
  if (!calls.WaitIdle(std::chrono::steady_clock::now() + grace)) {
    std::printf("tif-server: %d calls still in flight after the grace period; cancelling them\n",
                calls.in_flight());
    std::fflush(stdout);
  }
  server->Shutdown(std::chrono::system_clock::now());
  server->Wait();
  fit_pool.reset();  // fits still queued finish (and are stored) while the service exists
  std::printf("tif-server: stopped\n");
  return 0;
}
