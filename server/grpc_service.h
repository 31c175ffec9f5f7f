// The gRPC adapter (callback API) over TrustCore. Unary calls and stream steps run inline on
// the callback threads: they take microseconds and hold only one agent's lock. Fits run on the
// service's own bounded WorkPool, never in a reactor.
#ifndef TIF_SERVER_GRPC_SERVICE_H_
#define TIF_SERVER_GRPC_SERVICE_H_

#include <functional>
#include <memory>

#include "server/auth.h"
#include "server/trust_core.h"
#include "server/work_pool.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif::server {

// Called after a successful fit, before Fit returns (persistence). A non-OK status fails the Fit
// call; the detector is then removed again unless an older one existed, which is restored.
using FitCommitHook = std::function<absl::Status(const tif::v1::Detector&,
                                                 const std::shared_ptr<const FilterModel>&)>;

class TrustGrpcService final : public tif::v1::TrustService::CallbackService {
 public:
  // Not owned; both must outlive the service.
  TrustGrpcService(TrustCore* core, WorkPool* fit_pool, FitCommitHook on_fitted = {},
                   AuthGate auth = {})
      : core_(core), fit_pool_(fit_pool), on_fitted_(std::move(on_fitted)), auth_(std::move(auth)) {}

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

  // Runs a whole fit: the core's fit, then the commit hook. Used by the Fit reactor and REST.
  absl::StatusOr<tif::v1::Detector> FitAndCommit(FitSession& session);

 private:
  TrustCore* core_;
  WorkPool* fit_pool_;
  FitCommitHook on_fitted_;
  AuthGate auth_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_GRPC_SERVICE_H_
