// The trust service composed: the core, the fit pool, the service core and its gRPC adapter on a
// started gRPC server, built (and torn down) in the one order that is safe. tif-server
// (server/main.cc) and the embedded server (server/embedded_server.h) are both composed here, so
// they cannot drift apart; tif-server adds REST and /metrics over service().
#ifndef TIF_SERVER_SERVICE_HOST_H_
#define TIF_SERVER_SERVICE_HOST_H_

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/support/server_interceptor.h"
#include "server/auth.h"
#include "server/detector_store.h"
#include "server/grpc_service.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"

namespace tif::server {

struct ServiceHostOptions {
  Limits limits;
  int fit_threads = 2;
  int max_queued_fits = 64;       // fits waiting for the pool before a fit is refused
  int max_streams_per_client = 64;
  // Not owned; must outlive the host. Detectors persist there, and those it holds are restored
  // before the gRPC port accepts a call. Null: in memory only.
  const DetectorStore* store = nullptr;
  AuthGate auth;                     // no policy: no authentication
  CoreObserver* observer = nullptr;  // not owned (metrics); must outlive the host
  std::string address = "127.0.0.1:0";  // host:port; port 0 picks a free one
  std::shared_ptr<grpc::ServerCredentials> credentials;  // null: plaintext
  int max_receive_bytes = -1;        // largest gRPC message; -1: gRPC's default
  bool health_service = false;       // the standard gRPC health service (grpc.health.v1)
  // Not owned by the host: whatever they report to must outlive it.
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  // Called during the restore, after each stored detector is installed and before the next,
  // before the gRPC port opens: it makes the window in which nothing may answer for the service
  // observable (tests). Empty: nothing is called.
  std::function<void(const std::string& swarm, const std::string& agent)> on_restored;
};

// What the start restored from the store.
struct RestoreSummary {
  size_t loaded = 0;                 // detectors read from their files
  std::vector<std::string> skipped;  // "path: reason" for files that could not be read
  std::vector<std::string> refused;  // "swarm/agent: status" for detectors the core refused
};

class ServiceHost {
 public:
  // Builds the service, restores the store's detectors and starts the gRPC server. The error
  // of credentials that do not load, or UNAVAILABLE naming the address when the server cannot
  // listen there (a port in use: ports are never shared, an address not of this host).
  static absl::StatusOr<std::unique_ptr<ServiceHost>> Start(ServiceHostOptions options);

  // Shuts the server down (at once, unless Shutdown ran), then lets the fits still queued finish
  // (and be stored) while the service exists.
  ~ServiceHost();
  ServiceHost(const ServiceHost&) = delete;
  ServiceHost& operator=(const ServiceHost&) = delete;

  ServiceCore& service() { return *service_; }
  grpc::Server& server() { return *server_; }
  int port() const { return port_; }
  const RestoreSummary& restored() const { return restored_; }

  // Stops accepting calls; calls still running at `deadline` are cancelled. Returns once the
  // server has stopped.
  void Shutdown(std::chrono::system_clock::time_point deadline);

 private:
  explicit ServiceHost(const ServiceHostOptions& options);
  void Restore(const DetectorStore& store, const ServiceHostOptions& options);
  absl::Status Listen(ServiceHostOptions& options);

  TrustCore core_;
  std::unique_ptr<WorkPool> pool_;  // by pointer: drained before the service goes
  std::unique_ptr<ServiceCore> service_;
  std::unique_ptr<TrustGrpcService> grpc_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool shut_down_ = false;
  RestoreSummary restored_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_SERVICE_HOST_H_
