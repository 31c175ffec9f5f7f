// Prometheus metrics of the trust service, named by Prometheus's conventions (docs/design.md,
// "Conventions": base units, _total counters, histograms for latency). gRPC server metrics use
// the standard names grpc_server_started_total, grpc_server_handled_total{grpc_code},
// grpc_server_handling_seconds{grpc_type, grpc_service, grpc_method}, recorded by a server
// interceptor. Domain metrics: tif_messages_scored_total{swarm, decision},
// tif_recoveries_total{swarm, method}, tif_fitted_detectors, tif_fit_duration_seconds,
// tif_score_latency_seconds, tif_auth_failures_total{code}, tif_build_info. The swarm label is
// bounded: past max_swarm_labels distinct swarms, further ones are counted under swarm="other".
#ifndef TIF_SERVER_METRICS_H_
#define TIF_SERVER_METRICS_H_

#include <memory>
#include <mutex>
#include <set>
#include <string>

#include "absl/base/thread_annotations.h"
#include "grpcpp/support/server_interceptor.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"
#include "server/trust_core.h"

namespace tif::server {

class ServiceMetrics final : public CoreObserver {
 public:
  explicit ServiceMetrics(std::shared_ptr<prometheus::Registry> registry,
                          int max_swarm_labels = 64);

  const std::shared_ptr<prometheus::Registry>& registry() const { return registry_; }

  void RpcStarted(const std::string& type, const std::string& service, const std::string& method);
  void RpcHandled(const std::string& type, const std::string& service, const std::string& method,
                  int code, double seconds);
  // One REST request answered: `route` is its template ("POST /v1/swarms/{swarm}/agents/
  // {agent}:score", or "unmatched"), `status` the HTTP status.
  void HttpHandled(const std::string& route, int status, double seconds);

  // CoreObserver
  void OnVerdicts(const std::string& swarm, const VerdictCounts& counts,
                  const std::string& recovery_method, double seconds) override;
  void OnFit(double seconds) override;
  void OnDetectorCount(int count) override;
  // An unauthorised attempt (by status code, never by token).
  void AuthFailed(const absl::Status& status);

  // The interceptor factory to register with the grpc::ServerBuilder.
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> InterceptorFactory();

 private:
  std::string SwarmLabel(const std::string& swarm);

  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Counter>& started_;
  prometheus::Family<prometheus::Counter>& handled_;
  prometheus::Family<prometheus::Histogram>& handling_;
  prometheus::Family<prometheus::Counter>& http_requests_;
  prometheus::Family<prometheus::Histogram>& http_duration_;
  prometheus::Family<prometheus::Counter>& scored_;
  prometheus::Family<prometheus::Counter>& recoveries_;
  prometheus::Family<prometheus::Counter>& missing_;
  prometheus::Family<prometheus::Histogram>& condition_scale_;
  prometheus::Family<prometheus::Counter>& auth_failures_;
  prometheus::Gauge& fitted_;
  prometheus::Histogram& fit_duration_;
  prometheus::Histogram& score_latency_;
  const int max_swarm_labels_;
  std::mutex mu_;
  std::set<std::string> swarms_ ABSL_GUARDED_BY(mu_);
};

}  // namespace tif::server

#endif  // TIF_SERVER_METRICS_H_
