#include "server/metrics.h"

#include <chrono>

#include "absl/strings/str_split.h"

namespace tif::server {
namespace {

const char* kCodeNames[] = {"OK",          "Canceled",         "Unknown",          "InvalidArgument",
                            "DeadlineExceeded", "NotFound",     "AlreadyExists",    "PermissionDenied",
                            "ResourceExhausted", "FailedPrecondition", "Aborted",   "OutOfRange",
                            "Unimplemented", "Internal",        "Unavailable",      "DataLoss",
                            "Unauthenticated"};

prometheus::Histogram::BucketBoundaries LatencyBuckets() {
  return {1e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 1e-2, 2.5e-2, 5e-2,
          0.1,  0.25,   0.5,  1,    2.5,    5,    10};
}

std::string RpcType(grpc::experimental::ServerRpcInfo::Type type) {
  using Type = grpc::experimental::ServerRpcInfo::Type;
  switch (type) {
    case Type::UNARY: return "unary";
    case Type::CLIENT_STREAMING: return "client_stream";
    case Type::SERVER_STREAMING: return "server_stream";
    case Type::BIDI_STREAMING: return "bidi_stream";
  }
  return "unknown";
}

class MetricsInterceptor final : public grpc::experimental::Interceptor {
 public:
  MetricsInterceptor(grpc::experimental::ServerRpcInfo* info, ServiceMetrics* metrics)
      : metrics_(metrics), type_(RpcType(info->type())) {
    // "/tif.v1.TrustService/Score" -> service "tif.v1.TrustService", method "Score".
    std::vector<std::string> parts = absl::StrSplit(info->method(), '/', absl::SkipEmpty());
    service_ = parts.size() > 0 ? parts[0] : "unknown";
    method_ = parts.size() > 1 ? parts[1] : "unknown";
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::POST_RECV_INITIAL_METADATA)) {
      started_ = std::chrono::steady_clock::now();
      metrics_->RpcStarted(type_, service_, method_);
    }
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
      metrics_->RpcHandled(type_, service_, method_, methods->GetSendStatus().error_code(),
                           seconds);
    }
    methods->Proceed();
  }

 private:
  ServiceMetrics* metrics_;
  std::string type_, service_, method_;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
};

class MetricsInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit MetricsInterceptorFactory(ServiceMetrics* metrics) : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new MetricsInterceptor(info, metrics_);
  }

 private:
  ServiceMetrics* metrics_;
};

}  // namespace

ServiceMetrics::ServiceMetrics(std::shared_ptr<prometheus::Registry> registry, int max_swarm_labels)
    : registry_(std::move(registry)),
      started_(prometheus::BuildCounter()
                   .Name("grpc_server_started_total")
                   .Help("RPCs started on the server.")
                   .Register(*registry_)),
      handled_(prometheus::BuildCounter()
                   .Name("grpc_server_handled_total")
                   .Help("RPCs completed on the server, by status code.")
                   .Register(*registry_)),
      handling_(prometheus::BuildHistogram()
                    .Name("grpc_server_handling_seconds")
                    .Help("Time from the start of an RPC to its status, seconds.")
                    .Register(*registry_)),
      http_requests_(prometheus::BuildCounter()
                         .Name("tif_http_requests_total")
                         .Help("REST requests answered, by route template and HTTP status.")
                         .Register(*registry_)),
      http_duration_(prometheus::BuildHistogram()
                         .Name("tif_http_request_duration_seconds")
                         .Help("Time from a REST request's arrival to its answer, seconds.")
                         .Register(*registry_)),
      scored_(prometheus::BuildCounter()
                  .Name("tif_messages_scored_total")
                  .Help("Received messages scored, by swarm and trust decision.")
                  .Register(*registry_)),
      recoveries_(prometheus::BuildCounter()
                      .Name("tif_recoveries_total")
                      .Help("Untrusted messages replaced by a recovered one, by recovery method.")
                      .Register(*registry_)),
      missing_(prometheus::BuildCounter()
                   .Name("tif_messages_missing_total")
                   .Help("Senders absent from a frame (lost packets) that were predicted, by swarm.")
                   .Register(*registry_)),
      condition_scale_(prometheus::BuildHistogram()
                           .Name("tif_condition_scale")
                           .Help("Gate widening for a change of conditions per scored frame "
                                 "(1: the baseline's conditions), by swarm.")
                           .Register(*registry_)),
      auth_failures_(prometheus::BuildCounter()
                         .Name("tif_auth_failures_total")
                         .Help("Calls refused for a missing, invalid or foreign bearer token.")
                         .Register(*registry_)),
      fitted_(prometheus::BuildGauge()
                  .Name("tif_fitted_detectors")
                  .Help("Agents with a fitted detector on this server.")
                  .Register(*registry_)
                  .Add({})),
      fit_duration_(prometheus::BuildHistogram()
                        .Name("tif_fit_duration_seconds")
                        .Help("Time to fit one agent's detector, seconds.")
                        .Register(*registry_)
                        .Add({}, prometheus::Histogram::BucketBoundaries{
                                     0.01, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120})),
      score_latency_(prometheus::BuildHistogram()
                         .Name("tif_score_latency_seconds")
                         .Help("Time to score (and filter) one agent's frame, seconds.")
                         .Register(*registry_)
                         .Add({}, LatencyBuckets())),
      max_swarm_labels_(max_swarm_labels) {
  prometheus::BuildGauge()
      .Name("tif_build_info")
      .Help("Build information; the value is always 1.")
      .Register(*registry_)
      .Add({{"version", "0.1.0"}, {"compiler", __VERSION__}})
      .Set(1);
}

void ServiceMetrics::RpcStarted(const std::string& type, const std::string& service,
                                const std::string& method) {
  started_.Add({{"grpc_type", type}, {"grpc_service", service}, {"grpc_method", method}})
      .Increment();
}

void ServiceMetrics::HttpHandled(const std::string& route, int status, double seconds) {
  http_requests_.Add({{"route", route}, {"code", std::to_string(status)}}).Increment();
  http_duration_.Add({{"route", route}}, LatencyBuckets()).Observe(seconds);
}

void ServiceMetrics::RpcHandled(const std::string& type, const std::string& service,
                                const std::string& method, int code, double seconds) {
  const std::string code_name =
      code >= 0 && code < static_cast<int>(std::size(kCodeNames)) ? kCodeNames[code] : "Unknown";
  handled_
      .Add({{"grpc_type", type},
            {"grpc_service", service},
            {"grpc_method", method},
            {"grpc_code", code_name}})
      .Increment();
  handling_
      .Add({{"grpc_type", type}, {"grpc_service", service}, {"grpc_method", method}},
           LatencyBuckets())
      .Observe(seconds);
}

std::string ServiceMetrics::SwarmLabel(const std::string& swarm) {
  std::lock_guard<std::mutex> lock(mu_);
  if (swarms_.count(swarm)) return swarm;
  if (static_cast<int>(swarms_.size()) < max_swarm_labels_) {
    swarms_.insert(swarm);
    return swarm;
  }
  return "other";
}

void ServiceMetrics::OnVerdicts(const std::string& swarm, const VerdictCounts& counts,
                                const std::string& recovery_method, double seconds) {
  const std::string label = SwarmLabel(swarm);
  const int trusted = counts.trusted, untrusted = counts.untrusted, recovered = counts.recovered;
  if (counts.missing > 0) missing_.Add({{"swarm", label}}).Increment(counts.missing);
  condition_scale_
      .Add({{"swarm", label}},
           prometheus::Histogram::BucketBoundaries{1, 1.25, 1.5, 2, 3, 5, 8, 12, 18, 25, 50})
      .Observe(counts.condition_scale);
  if (trusted > 0) scored_.Add({{"swarm", label}, {"decision", "trusted"}}).Increment(trusted);
  if (untrusted > 0) {
    scored_.Add({{"swarm", label}, {"decision", "untrusted"}}).Increment(untrusted);
  }
  if (recovered > 0) {
    recoveries_.Add({{"swarm", label}, {"method", recovery_method}}).Increment(recovered);
  }
  score_latency_.Observe(seconds);
}

void ServiceMetrics::AuthFailed(const absl::Status& status) {
  auth_failures_.Add({{"code", absl::StatusCodeToString(status.code())}}).Increment();
}

void ServiceMetrics::OnFit(double seconds) { fit_duration_.Observe(seconds); }

void ServiceMetrics::OnDetectorCount(int count) { fitted_.Set(count); }

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
ServiceMetrics::InterceptorFactory() {
  return std::make_unique<MetricsInterceptorFactory>(this);
}

}  // namespace tif::server
