// REST/JSON next to gRPC, calling the same service core (server/service_core.h: the same auth,
// quota, fit pool and fit-and-persist path) and knowing nothing of gRPC, with the protobuf JSON
// mapping and strict parsing (unknown fields are errors). Routes:
//   POST   /v1/swarms/{swarm}/agents/{agent}:fit      FitBatch        -> Detector
//   POST   /v1/swarms/{swarm}/agents/{agent}:score    ScoreRequest    -> ScoreResponse
//   POST   /v1/swarms/{swarm}/agents/{agent}:filter   FilterRequest   -> FilterResponse
//   POST   /v1/swarms/{swarm}/agents/{agent}:reset    {}              -> {}
//   GET    /v1/swarms/{swarm}/agents/{agent}                          -> Detector
//   DELETE /v1/swarms/{swarm}/agents/{agent}                          -> {}
//   GET    /v1/swarms/{swarm}/agents                                  -> ListDetectorsResponse
//   GET    /v1/detectors                                              -> ListDetectorsResponse
//   POST   /v1/swarms/{swarm}:streamStep              StreamFilterRequest -> StreamFilterResponse
//   GET    /healthz                                   200 SERVING / 503 NOT_SERVING
// Authentication is the core's, with the "Authorization: Bearer" header; a route that names a
// swarm in its path has the core authorize it before the body is parsed.
// The path names the swarm and agent; a body that names different ones is a 400. Bodies are
// JSON: a request with a body and a Content-Type other than application/json (parameters such
// as charset allowed) is a 415 before its body is parsed; a body without a Content-Type is
// taken as JSON. A fit's or a stream step's body may use max_body_bytes; a score's, filter's or
// reset's is bounded by the largest frame the core's limits allow, so that a larger one is a
// 413 on its Content-Length, before it is read. Errors, the HTTP layer's included, are
// {"code": "INVALID_ARGUMENT", "message": "...", "details": [...]} (server/http_error.h) with
// the HTTP status mapped from the code (or one the codes cannot express: 413, 414, 415, 431).
#ifndef TIF_SERVER_REST_SERVICE_H_
#define TIF_SERVER_REST_SERVICE_H_

#include <atomic>
#include <functional>
#include <memory>
#include <regex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/http_server.h"
#include "server/service_core.h"

namespace tif::server {

struct RestOptions {
  size_t max_body_bytes = 64u << 20;
  double timeout_seconds = 10;  // reading a request, writing an answer, an idle connection
  // Told about every answer (for metrics): the route template ("unmatched" when none), the HTTP
  // status and the seconds from arrival to answer. Called from the thread that answers.
  std::function<void(const std::string& route, int status, double seconds)> on_answer;
  // HTTPS when set (the same files as gRPC's TLS); a client CA requires client certificates.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
};

class RestServer {
 public:
  // Not owned; must outlive the server.
  RestServer(ServiceCore* service, RestOptions options = {});
  ~RestServer();

  // Binds and serves on its own event-loop thread (server/http_server.h); returns the bound port
  // (port 0 picks a free one). UNAVAILABLE when the port is taken or the TLS files do not load.
  absl::StatusOr<int> Start(const std::string& host, int port);
  void Stop();
  void set_serving(bool serving) { serving_ = serving; }

 private:
  struct RouteEntry;
  using RouteHandler = std::function<void(const HttpRequest&, const std::smatch&, HttpResponder&)>;
  void AddRoutes();
  void AddAgentRoutes();
  void AddListRoutes();
  void AddRoute(std::string method, const std::string& pattern, const std::string& name,
                RouteHandler handle);
  void Dispatch(const HttpRequest& req, HttpResponder& respond) const;
  // A route whose body is `Request` naming one agent, answered by `call` on the core.
  template <typename Request, typename Call>
  void AddAgentCall(const std::string& verb, Call call);

  ServiceCore* service_;
  RestOptions options_;
  std::vector<RouteEntry> routes_;
  std::atomic<bool> serving_{false};
  std::unique_ptr<HttpServer> http_;  // last: stopped before the routes it calls go
};

}  // namespace tif::server

#endif  // TIF_SERVER_REST_SERVICE_H_
