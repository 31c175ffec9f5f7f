// The trust service in this process on 127.0.0.1 (a free port), in memory, without auth: the
// embedded default of tif-client and of tests that need a real gRPC server. Composed as
// tif-server is (server/service_host.h); its own target, so a client links the server only when
// it embeds one.
#ifndef TIF_SERVER_EMBEDDED_SERVER_H_
#define TIF_SERVER_EMBEDDED_SERVER_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "server/service_host.h"

namespace tif::server {

class EmbeddedServer {
 public:
  // The error when the service cannot start (ServiceHost::Start's codes).
  static absl::StatusOr<std::unique_ptr<EmbeddedServer>> Start();
  // As Start, for callers that cannot go on without it: a service that cannot start ends the
  // process with its error on stderr rather than leaving a client talking to no server.
  EmbeddedServer();
  // Stops accepting, then finishes the calls in flight.
  ~EmbeddedServer();
  EmbeddedServer(const EmbeddedServer&) = delete;
  EmbeddedServer& operator=(const EmbeddedServer&) = delete;

  // "127.0.0.1:<port>"
  const std::string& address() const { return address_; }

 private:
  explicit EmbeddedServer(std::unique_ptr<ServiceHost> host);

  std::unique_ptr<ServiceHost> host_;
  std::string address_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_EMBEDDED_SERVER_H_
