#include "server/rest_routes.h"

#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "google/api/annotations.pb.h"
#include "google/api/http.pb.h"

namespace tif::server {
namespace {

// One path segment's id, as route patterns match it: the API's ids never hold '/' or ':'.
constexpr char kIdGroup[] = "([^/:]+)";

std::string EscapeLiteral(absl::string_view text) {
  std::string out;
  for (char c : text) {
    if (absl::StrContains(R"(.^$|()[]{}*+?\)", c)) out += '\\';
    out += c;
  }
  return out;
}

// "swarms" -> "{swarm}": a collection's id in the singular, as resource names spell it.
std::string IdName(absl::string_view collection, absl::string_view variable) {
  if (collection.empty()) return absl::StrCat("{", variable, "}");
  if (absl::EndsWith(collection, "s")) collection.remove_suffix(1);
  return absl::StrCat("{", collection, "}");
}

// A variable "{field}" or "{field=pattern}" (without its braces) into `route`.
absl::Status AddVariable(absl::string_view variable, RestRoute& route) {
  const size_t equals = variable.find('=');
  const absl::string_view field = variable.substr(0, equals);
  const absl::string_view pattern =
      equals == absl::string_view::npos ? absl::string_view("*") : variable.substr(equals + 1);
  if (field.empty() || pattern.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("the variable {", variable, "} is empty"));
  }
  absl::string_view collection;
  bool first = true;
  for (absl::string_view segment : absl::StrSplit(pattern, '/')) {
    if (!first) {
      route.name += '/';
      route.pattern += '/';
    }
    first = false;
    if (segment == "*") {
      route.name += IdName(collection, field);
      route.pattern += kIdGroup;
    } else if (segment.empty() || absl::StrContains(segment, '*') ||
               absl::StrContains(segment, '{')) {
      return absl::InvalidArgumentError(
          absl::StrCat("the variable {", variable, "} has a segment '", segment,
                       "' that is neither a literal nor '*' ('**' is not supported)"));
    } else {
      route.name += std::string(segment);
      route.pattern += EscapeLiteral(segment);
      collection = segment;
    }
  }
  return absl::OkStatus();
}

// A binding's HTTP method and path template; an empty method for a custom pattern.
std::pair<std::string, std::string> MethodAndPath(const google::api::HttpRule& binding) {
  switch (binding.pattern_case()) {
    case google::api::HttpRule::kGet:
      return {"GET", binding.get()};
    case google::api::HttpRule::kPost:
      return {"POST", binding.post()};
    case google::api::HttpRule::kPut:
      return {"PUT", binding.put()};
    case google::api::HttpRule::kDelete:
      return {"DELETE", binding.delete_()};
    case google::api::HttpRule::kPatch:
      return {"PATCH", binding.patch()};
    default:
      return {"", ""};
  }
}

}  // namespace

absl::StatusOr<RestRoute> RouteOf(const std::string& rpc, const std::string& http_method,
                                  const std::string& path_template) {
  RestRoute route{rpc, http_method, "", ""};
  absl::string_view rest = path_template;
  if (!absl::StartsWith(rest, "/")) {
    return absl::InvalidArgumentError(
        absl::StrCat("the path template '", path_template, "' does not begin with '/'"));
  }
  while (!rest.empty()) {
    const size_t open = rest.find('{');
    const absl::string_view literal = rest.substr(0, open);
    if (absl::StrContains(literal, '}') || absl::StrContains(literal, '*')) {
      return absl::InvalidArgumentError(absl::StrCat("the path template '", path_template,
                                                     "' has '*' or '}' outside a variable"));
    }
    route.name += std::string(literal);
    route.pattern += EscapeLiteral(literal);
    if (open == absl::string_view::npos) break;
    const size_t close = rest.find('}', open);
    if (close == absl::string_view::npos ||
        rest.substr(open + 1, close - open - 1).find('{') != absl::string_view::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat("the path template '", path_template, "' has an unclosed variable"));
    }
    if (auto s = AddVariable(rest.substr(open + 1, close - open - 1), route); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("the path template '", path_template, "': ", s.message()));
    }
    rest.remove_prefix(close + 1);
  }
  route.name = absl::StrCat(http_method, " ", route.name);
  return route;
}

absl::StatusOr<std::vector<RestRoute>> RoutesOf(
    const google::protobuf::ServiceDescriptor& service) {
  std::vector<RestRoute> routes;
  for (int m = 0; m < service.method_count(); ++m) {
    const google::protobuf::MethodDescriptor& method = *service.method(m);
    if (!method.options().HasExtension(google::api::http)) continue;
    const google::api::HttpRule& rule = method.options().GetExtension(google::api::http);
    std::vector<const google::api::HttpRule*> bindings = {&rule};
    for (const auto& more : rule.additional_bindings()) bindings.push_back(&more);
    for (const google::api::HttpRule* binding : bindings) {
      const std::pair<std::string, std::string> verb = MethodAndPath(*binding);
      if (verb.first.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(method.full_name(),
                         ": a google.api.http binding without a GET, POST, "
                         "PUT, DELETE or PATCH path"));
      }
      auto route = RouteOf(method.name(), verb.first, verb.second);
      if (!route.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat(method.full_name(), ": ", route.status().message()));
      }
      route->body = method.client_streaming() ? RestBody::kStream : RestBody::kOneFrame;
      routes.push_back(*std::move(route));
    }
  }
  return routes;
}

std::vector<RestRoute> RestOnlyRoutes() {
  RestRoute fit = *RouteOf("FitBatch", "POST", "/v1/swarms/{swarm}/agents/{agent}:fit");
  fit.body = RestBody::kStream;
  return {std::move(fit), *RouteOf("Health", "GET", "/healthz")};
}

absl::StatusOr<std::vector<RestRoute>> TrustServiceRoutes() {
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName("tif.v1.TrustService");
  if (service == nullptr) return absl::InternalError("tif.v1.TrustService is not linked in");
  auto routes = RoutesOf(*service);
  if (!routes.ok()) return routes.status();
  for (RestRoute& route : RestOnlyRoutes()) routes->push_back(std::move(route));
  return routes;
}

std::vector<std::string> RouteMismatches(const std::vector<RestRoute>& routes,
                                         const std::set<std::string>& handled) {
  std::vector<std::string> problems;
  std::set<std::string> routed;
  for (const RestRoute& route : routes) {
    routed.insert(route.rpc);
    if (handled.count(route.rpc) == 0) {
      problems.push_back(
          absl::StrCat("the route ", route.name, " (", route.rpc, ") has no handler"));
    }
  }
  for (const std::string& rpc : handled) {
    if (routed.count(rpc) == 0)
      problems.push_back(absl::StrCat("the handler of ", rpc, " has no route"));
  }
  return problems;
}

}  // namespace tif::server
