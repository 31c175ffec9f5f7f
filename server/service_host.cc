#include "server/service_host.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "grpcpp/health_check_service_interface.h"

namespace tif::server {

ServiceHost::ServiceHost(const ServiceHostOptions& options)
    : core_(options.limits),
      pool_(std::make_unique<WorkPool>(options.fit_threads, options.max_queued_fits)),
      service_(std::make_unique<ServiceCore>(&core_, pool_.get(), options.store, options.auth,
                                             options.max_streams_per_client)),
      grpc_(std::make_unique<TrustGrpcService>(service_.get())) {
  core_.set_observer(options.observer);
}

absl::StatusOr<std::unique_ptr<ServiceHost>> ServiceHost::Start(ServiceHostOptions options) {
  std::unique_ptr<ServiceHost> host(new ServiceHost(options));
  // Before the port opens, so that a client that reaches the server finds it whole.
  if (options.store != nullptr) host->Restore(*options.store, options);
  if (auto s = host->Listen(options); !s.ok()) return s;
  return host;
}

void ServiceHost::Restore(const DetectorStore& store, const ServiceHostOptions& options) {
  RestoreReport report = store.LoadAll();
  restored_.loaded = report.detectors.size();
  restored_.skipped = std::move(report.skipped);
  for (auto& d : report.detectors) {
    auto installed = core_.Install(d.swarm, d.agent, std::move(d.model), d.fit_seconds,
                                   d.generation, d.episodes);
    if (!installed.ok()) {
      restored_.refused.push_back(
          absl::StrCat(d.swarm, "/", d.agent, ": ", installed.status().ToString()));
    }
    if (options.on_restored) options.on_restored(d.swarm, d.agent);
  }
}

absl::Status ServiceHost::Listen(ServiceHostOptions& options) {
  // A process-wide switch that applies to the servers built after it.
  if (options.health_service) grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.address,
                           options.credentials != nullptr ? options.credentials
                                                          : grpc::InsecureServerCredentials(),
                           &port_);
  // A second server on the same port must fail to start, not share the port's connections.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  if (options.max_receive_bytes >= 0) builder.SetMaxReceiveMessageSize(options.max_receive_bytes);
  builder.RegisterService(grpc_.get());
  if (!options.interceptors.empty()) {
    builder.experimental().SetInterceptorCreators(std::move(options.interceptors));
  }
  server_ = builder.BuildAndStart();
  if (server_ == nullptr || port_ == 0) {
    server_.reset();
    return absl::UnavailableError(absl::StrCat(
        "cannot listen on ", options.address,
        " for gRPC (the port is in use, or the address is not one of this host's)"));
  }
  return absl::OkStatus();
}

void ServiceHost::Shutdown(std::chrono::system_clock::time_point deadline) {
  if (shut_down_ || server_ == nullptr) return;
  shut_down_ = true;
  server_->Shutdown(deadline);
  server_->Wait();
}

ServiceHost::~ServiceHost() {
  Shutdown(std::chrono::system_clock::now());
  pool_.reset();  // queued fits finish while the service they use exists
}

}  // namespace tif::server
