// REST/JSON next to gRPC, calling the same service core (server/service_core.h: the same auth,
// quota, fit pool and fit-and-persist path) and knowing nothing of gRPC, with the protobuf JSON
// mapping and strict parsing (unknown fields are errors). The routes are the service's
// google.api.http options in proto/tif/v1/trust_service.proto, read at construction
// (server/rest_routes.h), each served by the handler of the method it names, plus two the proto
// cannot declare: POST /v1/swarms/{swarm}/agents/{agent}:fit with a FitBatch body, and
// GET /healthz (200 SERVING / 503 NOT_SERVING). A route without a handler, or a handler without
// a route, keeps the server from starting.
// Authentication is the core's, with the "Authorization: Bearer" header; a route that names a
// swarm in its path has the core authorize it before the body is parsed.
// The path names the swarm and agent; a body that names different ones is a 400. Bodies are
// JSON: a request with a body and a Content-Type other than application/json (parameters such
// as charset allowed) is a 415 before its body is parsed; a body without a Content-Type is
// taken as JSON. A route's body class (server/rest_routes.h, from the proto) sets its limit: a
// fit's or a stream step's body may use max_body_bytes; a score's, filter's or reset's (and any
// other route's) is bounded by the largest frame the core's limits allow, so that a larger one
// is a 413 on its Content-Length, before it is read. Errors, the HTTP layer's included, are
// {"code": "INVALID_ARGUMENT", "message": "...", "details": [...]} (server/http_error.h) with
// the HTTP status mapped from the code (or one the codes cannot express: 413, 414, 415, 431).
// Threads: the event loop matches routes and answers /healthz (and what no route matches), and
// nothing else: every route that calls the core (its JSON parsing, the core's work, which may
// wait for an agent's lock or the disk, and the JSON answer) runs on the server's workers, a fit
// on the core's fit pool, so a whole-swarm step never delays another connection or the health
// check. A request that finds the workers' queue full is answered at once: 429
// RESOURCE_EXHAUSTED with RetryInfo.
#ifndef TIF_SERVER_REST_SERVICE_H_
#define TIF_SERVER_REST_SERVICE_H_

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/http_server.h"
#include "server/rest_routes.h"
#include "server/service_core.h"
#include "server/work_pool.h"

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
  // Threads that run the routes calling the service core (all but /healthz; fits run on the
  // core's fit pool), so that the event loop only reads and writes: a whole-swarm step, a
  // listing or a delete that waits for a lock or the disk never delays another connection.
  // 0: one per core. More workers than cores buy no throughput for CPU-bound steps and take
  // the core the loop needs to answer /healthz at once.
  int work_threads = 0;
  // How much lower the workers' scheduling priority is than the loop's (nice levels): when
  // steps keep every core busy the loop still gets one the moment a request arrives, so health
  // checks and scrapes are not queued behind the steps. gRPC's threads keep their priority, so
  // on a full machine REST steps yield to gRPC ones as well. 0: the same priority.
  int work_nice = 5;
  // Requests waiting for a worker; one more is answered at once with 429 RESOURCE_EXHAUSTED
  // (RetryInfo) instead of queueing without bound.
  int max_queued_work = 256;
  // Called on the worker with the route's name just before its work runs (tests: a hook that
  // blocks makes work in flight observable). Empty: nothing is called.
  std::function<void(const std::string& route)> before_work;
};

class RestServer {
 public:
  // Not owned; must outlive the server.
  RestServer(ServiceCore* service, RestOptions options = {});
  ~RestServer();

  // Binds and serves on its own event-loop thread (server/http_server.h); returns the bound port
  // (port 0 picks a free one). UNAVAILABLE when the port is taken or the TLS files do not load.
  absl::StatusOr<int> Start(const std::string& host, int port);
  // Closes every connection (answers still being computed are dropped), then waits for the
  // work already running: once it returns, no thread of the server uses the service. Work
  // still queued is dropped unrun.
  void Stop();
  void set_serving(bool serving) { serving_ = serving; }

  // The methods (and REST-only routes) this server has handlers for, and what is wrong between
  // them and the proto's routes (empty when every route has a handler and every handler a
  // route; Start refuses to serve otherwise).
  const std::set<std::string>& handled() const { return handled_; }
  const std::vector<std::string>& route_problems() const { return route_problems_; }

 private:
  struct RouteEntry;
  // The path's ids (the route pattern's groups, in order).
  using PathIds = std::vector<std::string>;
  // May take the request's body (a fit's, handed to the fit pool).
  using RouteHandler = std::function<void(HttpRequest&, const PathIds&, HttpResponder&)>;
  struct Handler {
    RouteHandler handle;
    bool on_loop = false;  // quick and lock-free: answered on the event loop
  };
  void AddRoutes();
  std::map<std::string, Handler> Handlers() const;
  std::map<std::string, Handler> ResourceHandlers() const;
  Handler FitHandler() const;
  // A handler whose body is `Request` naming one agent, answered by `call` on the core.
  template <typename Request, typename Call>
  Handler AgentCall(Call call) const;
  // The route `method` and the decoded `path` reach, its ids into `ids` (may be null); null
  // when none does.
  const RouteEntry* Match(const std::string& method, const std::string& path, PathIds* ids) const;
  // The largest body a route of that class may have, under the options and the core's limits.
  size_t BodyLimit(RestBody body) const;
  void Dispatch(HttpRequest req, HttpResponder& respond) const;
  // Queues `route`'s work on the workers, or answers 429 at once when their queue is full.
  void Offload(const RouteEntry& route, HttpRequest req, PathIds ids,
               HttpResponder respond) const;

  ServiceCore* service_;
  RestOptions options_;
  std::vector<RouteEntry> routes_;
  std::set<std::string> handled_;
  std::vector<std::string> route_problems_;
  std::atomic<bool> serving_{false};
  std::atomic<bool> stopping_{false};  // queued work is dropped unrun
  std::unique_ptr<WorkPool> workers_;  // while started
  std::unique_ptr<HttpServer> http_;  // last: stopped before the routes it calls go
};

}  // namespace tif::server

#endif  // TIF_SERVER_REST_SERVICE_H_
