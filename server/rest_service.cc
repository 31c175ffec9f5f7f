#include "server/rest_service.h"

#include <algorithm>
#include <thread>
#include <chrono>
#include <regex>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/util/json_util.h"
#include "proto/rpc_status.h"
#include "server/http_error.h"
#include "server/rest_routes.h"

namespace tif::server {
namespace {

namespace pb = google::protobuf;

absl::Status ParseJson(const std::string& body, pb::Message* message) {
  if (body.empty()) return absl::OkStatus();  // an empty body is the empty message
  pb::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = pb::util::JsonStringToMessage(body, message, options);
  if (!status.ok()) {
    return rpc::InvalidField("body", absl::StrCat("request body is not a valid ",
                                                  message->GetDescriptor()->full_name(),
                                                  " in JSON: ", status.message().as_string()));
  }
  return absl::OkStatus();
}

HttpResponse Reply(const absl::Status& status, const pb::Message* body) {
  if (!status.ok()) return ErrorResponse(status);
  HttpResponse res;
  res.body = "{}";
  if (body != nullptr) {
    pb::util::JsonPrintOptions o;
    o.preserve_proto_field_names = false;
    res.body.clear();
    (void)pb::util::MessageToJsonString(*body, &res.body, o);
  }
  return res;
}

// Only JSON bodies are read. A body without a Content-Type is taken as JSON: scripts often send
// none, and the body is parsed strictly anyway. Any other media type is a 415, before parsing.
absl::Status CheckJsonBody(const HttpRequest& req) {
  const std::string type = req.Header("Content-Type");
  if (req.body.empty() || type.empty()) return absl::OkStatus();
  const absl::string_view media =
      absl::StripAsciiWhitespace(absl::string_view(type).substr(0, type.find(';')));
  if (absl::EqualsIgnoreCase(media, "application/json")) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat("Content-Type '", rpc::ValidUtf8(type.substr(0, 64)),
                   "' is not supported: the body must be JSON (application/json)"));
}

HttpResponse UnsupportedMediaType(const absl::Status& status) { return ErrorResponse(status, 415); }

// The largest JSON body a request about one frame (score, filter, reset) needs under `limits`:
// each value of the largest frame at the longest a double prints, with its comma, twice over
// for whitespace, and room for ids and field names. A larger body is refused on its
// Content-Length (413) before it is read, and so before it is parsed on the loop thread.
size_t FrameBodyLimit(const Limits& limits) {
  const size_t values = (static_cast<size_t>(std::max(limits.max_senders, 0)) + 1) *
                        (static_cast<size_t>(std::max(limits.max_message_values, 0)) + 8);
  return 2 * 25 * values + (64u << 10);
}

// Longer than any valid route (ids are at most 128 characters): no route, a 414.
constexpr size_t kMaxPathBytes = 8192;

int HexValue(char c) {
  return absl::ascii_isdigit(c) ? c - '0' : absl::ascii_tolower(c) - 'a' + 10;
}

// The request target's path with its %XX escapes decoded, as routes are matched.
std::string DecodedPath(absl::string_view target) {
  target = target.substr(0, target.find('?'));
  std::string path;
  for (size_t i = 0; i < target.size(); ++i) {
    if (target[i] == '%' && i + 2 < target.size() && absl::ascii_isxdigit(target[i + 1]) &&
        absl::ascii_isxdigit(target[i + 2])) {
      path += static_cast<char>(HexValue(target[i + 1]) * 16 + HexValue(target[i + 2]));
      i += 2;
    } else {
      path += target[i];
    }
  }
  return path;
}

template <typename Result>
HttpResponse Reply(const absl::StatusOr<Result>& result) {
  return Reply(result.status(), result.ok() ? &*result : nullptr);
}

// The path's swarm/agent win; a body that names others is refused.
template <typename Request>
absl::Status BindTarget(Request& r, const std::string& swarm, const std::string& agent) {
  if ((!r.swarm().empty() && r.swarm() != swarm) || (!r.agent().empty() && r.agent() != agent)) {
    return rpc::InvalidField(
        r.swarm() != swarm ? "swarm" : "agent",
        absl::StrCat("the body names swarms/", r.swarm(), "/agents/", r.agent(),
                     " but the path names swarms/", swarm, "/agents/", agent));
  }
  r.set_swarm(swarm);
  r.set_agent(agent);
  return absl::OkStatus();
}

// The paging query parameters of a list route, by their JSON name or their proto name.
absl::Status PageQuery(const HttpRequest& req, tif::v1::ListDetectorsRequest& r) {
  std::string value;
  if (req.QueryParam("pageSize", value) || req.QueryParam("page_size", value)) {
    int size = 0;
    if (!absl::SimpleAtoi(value, &size)) {
      return rpc::InvalidField("page_size", absl::StrCat("page_size '", rpc::ValidUtf8(value),
                                                         "' is not an integer"));
    }
    r.set_page_size(size);
  }
  if (req.QueryParam("pageToken", value) || req.QueryParam("page_token", value)) {
    r.set_page_token(value);
  }
  return absl::OkStatus();
}

}  // namespace

// One route: a method and a path pattern whose groups are the path's parameters.
struct RestServer::RouteEntry {
  std::string name;  // "POST /v1/swarms/{swarm}/agents/{agent}:score": the metrics label
  std::string method;
  std::regex pattern;
  RouteHandler handle;
  bool on_loop = false;  // quick and lock-free: answered on the event loop
  size_t body_limit = 0;  // bytes, from the route's body class
};

namespace {

CallContext CallOf(const HttpRequest& req) {
  Caller caller;
  caller.authorization = req.Header("Authorization");
  caller.address = req.remote_address;
  return CallContext(std::move(caller));
}

// A fit that arrived whole (REST's FitBatch) as the core's Fit stream would have had it: a
// header naming the path's agent, then the frames, then the fit and its commit. Runs on the fit
// pool: parsing a large baseline and fitting it take seconds.
HttpResponse FitBatchAnswer(ServiceCore& service, CallContext& call, const std::string& body,
                            const std::string& swarm, const std::string& agent) {
  tif::v1::FitBatch batch;
  if (auto s = ParseJson(body, &batch); !s.ok()) return Reply(s, nullptr);
  FitSession session(service.limits());
  tif::v1::FitRequest header;
  header.mutable_header()->set_swarm(swarm);
  header.mutable_header()->set_agent(agent);
  *header.mutable_header()->mutable_spec() = batch.spec();
  absl::Status s = service.AddToFit(call, session, header);
  for (int i = 0; s.ok() && i < batch.frames_size(); ++i) {
    tif::v1::FitRequest r;
    *r.mutable_frame() = batch.frames(i);
    s = service.AddToFit(call, session, r);
  }
  if (!s.ok()) return Reply(s, nullptr);
  return Reply(service.FitAndCommit(call, session));
}

}  // namespace

RestServer::RestServer(ServiceCore* service, RestOptions options)
    : service_(service), options_(std::move(options)) {
  HttpServerOptions http;
  http.max_body_bytes = options_.max_body_bytes;
  // The limit of the route the request will reach; one that reaches none (a 404 whatever its
  // body) gets no more room than a frame.
  http.body_limit = [this](absl::string_view method, absl::string_view target) {
    const RouteEntry* route = Match(std::string(method), DecodedPath(target), nullptr);
    return route != nullptr ? route->body_limit : BodyLimit(RestBody::kOneFrame);
  };
  http.timeout_seconds = options_.timeout_seconds;
  http.tls_cert_file = options_.tls_cert_file;
  http.tls_key_file = options_.tls_key_file;
  http.tls_client_ca_file = options_.tls_client_ca_file;
  http_ = std::make_unique<HttpServer>(
      http, [this](HttpRequest req, HttpResponder respond) { Dispatch(std::move(req), respond); });
  AddRoutes();
}

RestServer::~RestServer() { Stop(); }

size_t RestServer::BodyLimit(RestBody body) const {
  return body == RestBody::kStream
             ? options_.max_body_bytes
             : std::min(options_.max_body_bytes, FrameBodyLimit(service_->limits()));
}

const RestServer::RouteEntry* RestServer::Match(const std::string& method, const std::string& path,
                                                PathIds* ids) const {
  if (path.size() > kMaxPathBytes) return nullptr;
  std::smatch match;
  for (const auto& r : routes_) {
    if (r.method == method && std::regex_match(path, match, r.pattern)) {
      for (size_t i = 1; ids != nullptr && i < match.size(); ++i) ids->push_back(match[i].str());
      return &r;
    }
  }
  return nullptr;
}

void RestServer::Dispatch(HttpRequest req, HttpResponder& answer) const {
  PathIds ids;
  const RouteEntry* route = Match(req.method, req.path, &ids);
  HttpResponder respond = answer;
  if (options_.on_answer) {
    respond = [answer, on_answer = options_.on_answer,
               name = route != nullptr ? route->name : std::string("unmatched"),
               started = std::chrono::steady_clock::now()](HttpResponse res) {
      on_answer(name, res.status,
                std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
      answer(std::move(res));
    };
  }
  if (req.path.size() > kMaxPathBytes) {
    return respond(ErrorResponse(absl::InvalidArgumentError("the request path is too long"), 414));
  }
  if (route == nullptr) {
    return respond(Reply(absl::NotFoundError(absl::StrCat("no route for ", req.method, " ",
                                                          req.path)),
                         nullptr));
  }
  if (route->on_loop) return route->handle(req, ids, respond);
  Offload(*route, std::move(req), std::move(ids), std::move(respond));
}

void RestServer::Offload(const RouteEntry& route, HttpRequest req, PathIds ids,
                         HttpResponder respond) const {
  // The task owns the request; the route lives as long as the server, which waits for running
  // work before it goes (Stop).
  auto task = [this, &route, req = std::move(req), ids = std::move(ids), respond]() mutable {
    if (stopping_.load()) return;  // nobody would read the answer
    if (options_.before_work) options_.before_work(route.name);
    route.handle(req, ids, respond);
  };
  if (!workers_->Submit(std::move(task))) {
    respond(ErrorResponse(rpc::WithRetryInfo(
        absl::ResourceExhaustedError(absl::StrCat(
            "too many REST requests are waiting for this server's workers (",
            options_.max_queued_work, "); retry later")),
        absl::Milliseconds(100))));
  }
}

template <typename Request, typename Call>
RestServer::Handler RestServer::AgentCall(Call call) const {
  return {[this, call](const HttpRequest& req, const PathIds& ids, HttpResponder& respond) {
    CallContext context = CallOf(req);
    if (auto s = service_->Admit(context, ids[0]); !s.ok()) return respond(Reply(s, nullptr));
    if (auto s = CheckJsonBody(req); !s.ok()) return respond(UnsupportedMediaType(s));
    Request r;
    absl::Status s = ParseJson(req.body, &r);
    if (s.ok()) s = BindTarget(r, ids[0], ids[1]);
    if (!s.ok()) return respond(Reply(s, nullptr));
    respond(call(*service_, context, r));
  }};
}

// The proto's routes (and the REST-only ones) with the handlers of the methods they name.
void RestServer::AddRoutes() {
  const std::map<std::string, Handler> handlers = Handlers();
  for (const auto& [rpc, handler] : handlers) handled_.insert(rpc);
  auto routes = TrustServiceRoutes();
  if (!routes.ok()) {
    route_problems_.push_back(std::string(routes.status().message()));
    return;
  }
  route_problems_ = RouteMismatches(*routes, handled_);
  for (const RestRoute& route : *routes) {
    const auto it = handlers.find(route.rpc);
    if (it == handlers.end()) continue;
    routes_.push_back({route.name, route.http_method, std::regex(route.pattern), it->second.handle,
                       it->second.on_loop, BodyLimit(route.body)});
  }
}

// The handlers, by the method (or REST-only route) each serves; their paths come from the
// proto. The ids are the path's, in order: the swarm, then the agent.
std::map<std::string, RestServer::Handler> RestServer::Handlers() const {
  std::map<std::string, Handler> handlers = ResourceHandlers();
  handlers["Score"] = AgentCall<tif::v1::ScoreRequest>(
      [](ServiceCore& service, CallContext& call, const tif::v1::ScoreRequest& r) {
        return Reply(service.Score(call, r));
      });
  handlers["Filter"] = AgentCall<tif::v1::FilterRequest>(
      [](ServiceCore& service, CallContext& call, const tif::v1::FilterRequest& r) {
        return Reply(service.Filter(call, r));
      });
  handlers["ResetAgent"] = AgentCall<tif::v1::ResetAgentRequest>(
      [](ServiceCore& service, CallContext& call, const tif::v1::ResetAgentRequest& r) {
        return Reply(service.ResetAgent(call, r), nullptr);
      });
  handlers["StreamFilter"] = {[this](const HttpRequest& req, const PathIds& ids,
                                     HttpResponder& respond) {
    CallContext call = CallOf(req);
    if (auto s = service_->Admit(call, ids[0]); !s.ok()) return respond(Reply(s, nullptr));
    if (auto s = CheckJsonBody(req); !s.ok()) return respond(UnsupportedMediaType(s));
    tif::v1::StreamFilterRequest r;
    absl::Status s = ParseJson(req.body, &r);
    if (s.ok() && !r.swarm().empty() && r.swarm() != ids[0]) {
      s = rpc::InvalidField("swarm", "the body names another swarm than the path");
    }
    if (!s.ok()) return respond(Reply(s, nullptr));
    r.set_swarm(ids[0]);
    respond(Reply(service_->StreamStep(call, r)));
  }};
  handlers["FitBatch"] = FitHandler();
  handlers["Health"] = {[this](const HttpRequest&, const PathIds&, HttpResponder& respond) {
                          const bool serving = serving_.load();
                          HttpResponse res;
                          res.status = serving ? 200 : 503;
                          res.body = serving ? R"({"status":"SERVING"})"
                                             : R"({"status":"NOT_SERVING"})";
                          respond(std::move(res));
                        },
                        /*on_loop=*/true};
  return handlers;
}

// The detectors as resources: get, delete, and the listings (one swarm's agents from the
// path, or every swarm's, the operator's, from the query).
std::map<std::string, RestServer::Handler> RestServer::ResourceHandlers() const {
  std::map<std::string, Handler> handlers;
  handlers["GetDetector"] = {[this](const HttpRequest& req, const PathIds& ids,
                                    HttpResponder& respond) {
    CallContext call = CallOf(req);
    tif::v1::GetDetectorRequest r;
    r.set_swarm(ids[0]);
    r.set_agent(ids[1]);
    respond(Reply(service_->GetDetector(call, r)));
  }};
  handlers["DeleteDetector"] = {[this](const HttpRequest& req, const PathIds& ids,
                                       HttpResponder& respond) {
    CallContext call = CallOf(req);
    tif::v1::DeleteDetectorRequest r;
    r.set_swarm(ids[0]);
    r.set_agent(ids[1]);
    respond(Reply(service_->DeleteAndCommit(call, r), nullptr));
  }};
  handlers["ListDetectors"] = {[this](const HttpRequest& req, const PathIds& ids,
                                      HttpResponder& respond) {
    tif::v1::ListDetectorsRequest r;
    std::string value;
    if (!ids.empty()) {
      r.set_swarm(ids[0]);
    } else {
      if (req.QueryParam("swarm", value)) r.set_swarm(value);
      if (req.QueryParam("parent", value)) r.set_parent(value);
    }
    if (auto s = PageQuery(req, r); !s.ok()) return respond(Reply(s, nullptr));
    CallContext call = CallOf(req);
    respond(Reply(service_->ListDetectors(call, r)));
  }};
  return handlers;
}

// A fit from one body, on the core's fit pool under its queue limit and the client's quota;
// the answer comes from the pool, whose fits may outlast this server (not the service).
RestServer::Handler RestServer::FitHandler() const {
  return {[this](HttpRequest& req, const PathIds& ids, HttpResponder& respond) {
            const std::string swarm = ids[0], agent = ids[1];
            CallContext call = CallOf(req);
            if (auto s = service_->Admit(call, swarm); !s.ok()) return respond(Reply(s, nullptr));
            if (auto s = CheckJsonBody(req); !s.ok()) return respond(UnsupportedMediaType(s));
            auto body = std::make_shared<std::string>(std::move(req.body));
            const absl::Status queued = service_->RunFit(
                call, [service = service_, body, swarm, agent, respond](CallContext& call) {
                  HttpResponse res = FitBatchAnswer(*service, call, *body, swarm, agent);
                  return std::function<void()>([respond, res] { respond(res); });
                });
            if (!queued.ok()) respond(Reply(queued, nullptr));
          },
          /*on_loop=*/true};
}

absl::StatusOr<int> RestServer::Start(const std::string& host, int port) {
  if (!route_problems_.empty()) {
    return absl::InternalError(absl::StrCat("the REST routes and their handlers do not match: ",
                                            absl::StrJoin(route_problems_, "; ")));
  }
  if (workers_ == nullptr) {
    const int threads = options_.work_threads > 0
                            ? options_.work_threads
                            : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    workers_ = std::make_unique<WorkPool>(threads, options_.max_queued_work,
                                          options_.work_nice);
  }
  stopping_ = false;
  auto bound = http_->Start(host, port);
  if (!bound.ok()) return absl::UnavailableError(absl::StrCat(bound.status().message(), " (REST)"));
  return bound;
}

void RestServer::Stop() {
  stopping_ = true;
  // The loop first: once it has stopped, nothing is queued any more and every answer is
  // dropped; then the work already running finishes, before the service may go.
  if (http_) http_->Stop();
  workers_.reset();
}

}  // namespace tif::server
