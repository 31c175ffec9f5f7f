// The gRPC adapter (callback API) over the service core (server/service_core.h): it turns calls
// into core calls and statuses back, and nothing else (names, authorization, quotas and fits are
// the core's). Unary calls and stream steps run inline on the callback threads: they wait on no
// other call and hold only the agents' locks. Fits run on the core's bounded fit pool, never in a
// reactor.
#ifndef TIF_SERVER_GRPC_SERVICE_H_
#define TIF_SERVER_GRPC_SERVICE_H_

#include <string>

#include "server/service_core.h"
#include "tif/v1/trust_service.grpc.pb.h"

namespace tif::server {

// The host of a gRPC peer string ("ipv4:127.0.0.1:5555" -> "127.0.0.1", "ipv6:[::1]:5555" ->
// "::1"), as an HTTP server gives a remote address.
std::string PeerAddress(const std::string& peer);

class TrustGrpcService final : public tif::v1::TrustService::CallbackService {
 public:
  // Not owned; must outlive the service.
  explicit TrustGrpcService(ServiceCore* service) : service_(service) {}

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

 private:
  ServiceCore* service_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_GRPC_SERVICE_H_
