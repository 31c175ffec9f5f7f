// The trust service in this process on 127.0.0.1 (a free port), in memory, without auth: the
// embedded default of tif-client and of tests that need a real gRPC server. Its own target, so
// a client links the server only when it embeds one.
#ifndef TIF_SERVER_EMBEDDED_SERVER_H_
#define TIF_SERVER_EMBEDDED_SERVER_H_

#include <memory>
#include <string>

#include "grpcpp/grpcpp.h"
#include "server/grpc_service.h"
#include "server/service_core.h"
#include "server/trust_core.h"
#include "server/work_pool.h"

namespace tif::server {

class EmbeddedServer {
 public:
  EmbeddedServer();
  // Stops accepting, then finishes the calls in flight.
  ~EmbeddedServer();
  EmbeddedServer(const EmbeddedServer&) = delete;
  EmbeddedServer& operator=(const EmbeddedServer&) = delete;

  // "127.0.0.1:<port>"
  const std::string& address() const { return address_; }

 private:
  TrustCore core_;
  WorkPool pool_{2, 64};
  ServiceCore service_{&core_, &pool_};
  TrustGrpcService grpc_{&service_};
  std::unique_ptr<grpc::Server> server_;
  std::string address_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_EMBEDDED_SERVER_H_
