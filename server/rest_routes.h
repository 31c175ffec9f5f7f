// The REST routes, read from the service's google.api.http options (proto/tif/v1/
// trust_service.proto), so that the proto is the one place a route is declared: the REST
// server (server/rest_service.h) builds its route table from them at construction, and the
// OpenAPI document (proto/openapi/) is generated from the same options. What the proto cannot
// declare (a whole fit in one body: a client stream has no REST mapping; the health check) is
// declared once, in RestOnlyRoutes().
//
// Path templates follow google.api.http: literal segments, variables "{field}" (one segment)
// or "{field=pattern}" whose pattern is literal segments and "*" (one segment each), and an
// optional ":verb" at the end. A route's name spells each "*" after the collection before it,
// in the singular, as the API's resource names read: "{name=swarms/*/agents/*}" is
// "swarms/{swarm}/agents/{agent}".
//
// A route's body class comes from the same source: the REST form of a client-streaming method
// carries in one body what the stream carries in many messages (a StreamFilter step holds every
// agent's frame, FitBatch a whole baseline), so it may use the server's whole body limit; the
// body of any other route is about one frame at most, and a larger one is refused unread.
#ifndef TIF_SERVER_REST_ROUTES_H_
#define TIF_SERVER_REST_ROUTES_H_

#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "google/protobuf/descriptor.h"

namespace tif::server {

// What a route's request body may hold (see the file comment).
enum class RestBody {
  kOneFrame,  // a request about one frame, or none
  kStream,    // what a client stream would send in many messages
};

struct RestRoute {
  std::string rpc;          // the method it serves ("Score"), or a REST-only route's name
  std::string http_method;  // "GET", "POST", "DELETE", ...
  std::string name;         // "POST /v1/swarms/{swarm}/agents/{agent}:score": the metrics label
  std::string pattern;      // a regular expression whose groups are the path's ids, in order
  RestBody body = RestBody::kOneFrame;
};

// A path template's route: INVALID_ARGUMENT naming what does not parse ("**", an unclosed
// variable, a variable inside a variable).
absl::StatusOr<RestRoute> RouteOf(const std::string& rpc, const std::string& http_method,
                                  const std::string& path_template);

// Every binding (and additional binding) of `service`'s methods, in declaration order, each
// with its method's body class; a method without the option has none. INVALID_ARGUMENT naming
// the method whose template does not parse.
absl::StatusOr<std::vector<RestRoute>> RoutesOf(const google::protobuf::ServiceDescriptor& service);

// tif.v1.TrustService's routes, then RestOnlyRoutes().
absl::StatusOr<std::vector<RestRoute>> TrustServiceRoutes();

// The routes the proto cannot declare: POST .../agents/{agent}:fit ("FitBatch", the client
// stream Fit in one body) and GET /healthz ("Health").
std::vector<RestRoute> RestOnlyRoutes();

// What is wrong between `routes` and the methods a server has handlers for: a route with no
// handler, a handler that no route reaches; empty when they match.
std::vector<std::string> RouteMismatches(const std::vector<RestRoute>& routes,
                                         const std::set<std::string>& handled);

}  // namespace tif::server

#endif  // TIF_SERVER_REST_ROUTES_H_
