// The gRPC adapter (callback API) over TrustCore. Unary calls and stream steps run inline on
// the callback threads: they take microseconds and hold only one agent's lock. Fits run on the
// service's own bounded WorkPool, never in a reactor.
#ifndef TIF_SERVER_GRPC_SERVICE_H_
#define TIF_SERVER_GRPC_SERVICE_H_

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "server/auth.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif::server {

// Where fitted detectors are made durable (server/detector_store.h). The service saves a fitted
// model before it installs it, so a Fit that returns OK survives a crash and a model that could
// not be saved is never served; it removes the file before it deletes the detector, so a deleted
// detector does not come back at the next start.
class DetectorPersistence {
 public:
  virtual ~DetectorPersistence() = default;
  virtual absl::Status Save(const tif::v1::Detector& detector, const FilterModel& model) const = 0;
  virtual absl::Status Remove(const std::string& swarm, const std::string& agent) const = 0;
};

// Open streams (Fit and StreamFilter, and REST fits) per client, so one client cannot hold every
// reactor. A client is an authenticated identity when there is one (behind a proxy every client
// has the proxy's address), else its IP address (TrustGrpcService::ClientOf). Thread-safe.
class StreamQuota {
 public:
  explicit StreamQuota(int max_per_client) : max_(max_per_client) {}
  // False when the client already has max_per_client open streams (0: no limit).
  bool Acquire(const std::string& client);
  void Release(const std::string& client);
  int max_per_client() const { return max_; }

 private:
  const int max_;
  std::mutex mu_;
  std::map<std::string, int> open_ ABSL_GUARDED_BY(mu_);
};

// The host of a gRPC peer string ("ipv4:127.0.0.1:5555" -> "127.0.0.1", "ipv6:[::1]:5555" ->
// "::1"), as an HTTP server gives a remote address.
std::string PeerAddress(const std::string& peer);

class TrustGrpcService final : public tif::v1::TrustService::CallbackService {
 public:
  // Not owned; all must outlive the service. `persistence` may be null (in memory only).
  TrustGrpcService(TrustCore* core, WorkPool* fit_pool,
                   const DetectorPersistence* persistence = nullptr, AuthGate auth = {},
                   int max_streams_per_client = 64)
      : core_(core),
        fit_pool_(fit_pool),
        persistence_(persistence),
        auth_(std::move(auth)),
        streams_(max_streams_per_client) {}

  const AuthGate& auth() const { return auth_; }

  grpc::ServerReadReactor<tif::v1::FitRequest>* Fit(grpc::CallbackServerContext* context,
                                                     tif::v1::Detector* response) override;
  grpc::ServerUnaryReactor* Score(grpc::CallbackServerContext* context,
                                  const tif::v1::ScoreRequest* request,
                                  tif::v1::ScoreResponse* response) override;
  grpc::ServerUnaryReactor* Filter(grpc::CallbackServerContext* context,
                                   const tif::v1::FilterRequest* request,
                                   tif::v1::FilterResponse* response) override;
  grpc::ServerBidiReactor<tif::v1::StreamFilterRequest, tif::v1::StreamFilterResponse>*
  StreamFilter(grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* GetDetector(grpc::CallbackServerContext* context,
                                        const tif::v1::GetDetectorRequest* request,
                                        tif::v1::Detector* response) override;
  grpc::ServerUnaryReactor* ListDetectors(grpc::CallbackServerContext* context,
                                          const tif::v1::ListDetectorsRequest* request,
                                          tif::v1::ListDetectorsResponse* response) override;
  grpc::ServerUnaryReactor* DeleteDetector(grpc::CallbackServerContext* context,
                                           const tif::v1::DeleteDetectorRequest* request,
                                           tif::v1::DeleteDetectorResponse* response) override;
  grpc::ServerUnaryReactor* ResetAgent(grpc::CallbackServerContext* context,
                                       const tif::v1::ResetAgentRequest* request,
                                       tif::v1::ResetAgentResponse* response) override;

  // Runs a whole fit: the core's fit, saving, then installing. Used by the Fit reactor and REST.
  // When `abandoned` says so after the fit (the caller went away), nothing is committed and the
  // answer is CANCELLED.
  absl::StatusOr<tif::v1::Detector> FitAndCommit(FitSession& session,
                                                 const std::function<bool()>& abandoned = {});
  // Runs `work` (a REST fit) on the fit pool: the same threads, queue limit and per-client
  // quota as a gRPC Fit, the quota held while it runs. `work` returns what answers the caller,
  // which runs after the quota is released (and must not touch the service). RESOURCE_EXHAUSTED,
  // and `work` is not run, when the queue is full or `client` already has its quota.
  absl::Status RunOnFitPool(const std::string& client,
                            std::function<std::function<void()>()> work);
  // The quota key of an HTTP caller (see StreamQuota): its authenticated token, else its
  // address, the same key a gRPC call from there gets.
  std::string ClientOf(absl::string_view authorization, const std::string& address) const;
  // Removes the stored file, then the detector. Used by DeleteDetector and REST.
  absl::Status DeleteAndCommit(const tif::v1::DeleteDetectorRequest& request);

 private:
  std::string ClientOf(const grpc::CallbackServerContext* context) const;

  TrustCore* core_;
  WorkPool* fit_pool_;
  const DetectorPersistence* persistence_;
  AuthGate auth_;
  StreamQuota streams_;
  // Save + install (and remove + delete) of one agent must not interleave with another's on the
  // same agent, or the file and the served model could come from different fits.
  std::mutex commit_mu_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_GRPC_SERVICE_H_
