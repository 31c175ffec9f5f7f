#include "server/rest_service.h"

#include "absl/strings/str_cat.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "httplib.h"
#include "server/status_convert.h"

namespace tif::server {
namespace {

namespace pb = google::protobuf;

absl::Status ParseJson(const std::string& body, pb::Message* message) {
  if (body.empty()) return absl::OkStatus();  // an empty body is the empty message
  pb::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = pb::util::JsonStringToMessage(body, message, options);
  if (!status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("request body is not a valid ",
                                                   message->GetDescriptor()->full_name(),
                                                   " in JSON: ", status.message().as_string()));
  }
  return absl::OkStatus();
}

// The length of the valid UTF-8 sequence at the start of `text` (RFC 3629: no overlong forms,
// no surrogates, nothing past U+10FFFF), or 0.
int Utf8SequenceLength(absl::string_view text) {
  const auto byte = [&](size_t i) { return static_cast<unsigned char>(text[i]); };
  const unsigned char c = byte(0);
  if (c < 0x80) return 1;
  int length;
  unsigned char low = 0x80, high = 0xbf;  // allowed range of the second byte
  if (c >= 0xc2 && c <= 0xdf) {
    length = 2;
  } else if (c >= 0xe0 && c <= 0xef) {
    length = 3;
    if (c == 0xe0) low = 0xa0;   // overlong
    if (c == 0xed) high = 0x9f;  // surrogates
  } else if (c >= 0xf0 && c <= 0xf4) {
    length = 4;
    if (c == 0xf0) low = 0x90;   // overlong
    if (c == 0xf4) high = 0x8f;  // past U+10FFFF
  } else {
    return 0;
  }
  if (text.size() < static_cast<size_t>(length) || byte(1) < low || byte(1) > high) return 0;
  for (int k = 2; k < length; ++k) {
    if ((byte(k) & 0xc0) != 0x80) return 0;
  }
  return length;
}

// `text` with every byte that is not part of valid UTF-8 replaced by '?': error messages can
// quote request bytes (a path is arbitrary bytes), and JSON must be UTF-8.
std::string ValidUtf8(absl::string_view text) {
  std::string out;
  out.reserve(text.size());
  while (!text.empty()) {
    const int length = Utf8SequenceLength(text);
    if (length > 0) {
      out.append(text.data(), length);
      text.remove_prefix(length);
    } else {
      out.push_back('?');
      text.remove_prefix(1);
    }
  }
  return out;
}

void Reply(httplib::Response& res, const absl::Status& status, const pb::Message* body) {
  if (!status.ok()) {
    res.status = ToHttpStatus(status.code());
    std::string message;
    pb::util::JsonPrintOptions o;
    // Build {"code": ..., "message": ...} with a Struct so the message is escaped correctly.
    pb::Struct error;
    (*error.mutable_fields())["code"].set_string_value(absl::StatusCodeToString(status.code()));
    (*error.mutable_fields())["message"].set_string_value(ValidUtf8(status.message()));
    (void)pb::util::MessageToJsonString(error, &message, o);
    res.set_content(message, "application/json");
    return;
  }
  std::string json = "{}";
  if (body != nullptr) {
    pb::util::JsonPrintOptions o;
    o.preserve_proto_field_names = false;
    json.clear();
    (void)pb::util::MessageToJsonString(*body, &json, o);
  }
  res.status = 200;
  res.set_content(json, "application/json");
}

// The path's swarm/agent win; a body that names others is refused.
template <typename Request>
absl::Status BindTarget(Request& r, const std::string& swarm, const std::string& agent) {
  if ((!r.swarm().empty() && r.swarm() != swarm) || (!r.agent().empty() && r.agent() != agent)) {
    return absl::InvalidArgumentError(absl::StrCat("the body names swarms/", r.swarm(), "/agents/",
                                                   r.agent(), " but the path names swarms/",
                                                   swarm, "/agents/", agent));
  }
  r.set_swarm(swarm);
  r.set_agent(agent);
  return absl::OkStatus();
}

}  // namespace

absl::Status RestServer::Authorize(const httplib::Request& req, const std::string& swarm) const {
  return fits_->auth().Check(swarm, req.get_header_value("Authorization"));
}

RestServer::RestServer(TrustCore* core, TrustGrpcService* fits, RestOptions options)
    : core_(core), fits_(fits), options_(std::move(options)) {
  if (!options_.tls_cert_file.empty()) {
    http_ = std::make_unique<httplib::SSLServer>(
        options_.tls_cert_file.c_str(), options_.tls_key_file.c_str(),
        options_.tls_client_ca_file.empty() ? nullptr : options_.tls_client_ca_file.c_str());
  } else {
    http_ = std::make_unique<httplib::Server>();
  }
  Route();
}

RestServer::~RestServer() { Stop(); }

void RestServer::Route() {
  http_->set_payload_max_length(options_.max_body_bytes);
  // Without it, keep-alive request/response pairs stall on delayed ACKs (40 ms each).
  http_->set_tcp_nodelay(true);
  // httplib's default adds SO_REUSEPORT, with which a second server binds the same port and
  // takes some of its connections; SO_REUSEADDR alone only allows a restart over TIME_WAIT.
  http_->set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  const std::string agent_path = R"(/v1/swarms/([^/:]+)/agents/([^/:]+))";

  http_->Post(agent_path + ":fit", [this](const httplib::Request& req, httplib::Response& res) {
    if (auto s = Authorize(req, req.matches[1]); !s.ok()) return Reply(res, s, nullptr);
    tif::v1::FitBatch batch;
    if (auto s = ParseJson(req.body, &batch); !s.ok()) return Reply(res, s, nullptr);
    FitSession session(core_->limits());
    tif::v1::FitRequest header;
    header.mutable_header()->set_swarm(req.matches[1]);
    header.mutable_header()->set_agent(req.matches[2]);
    *header.mutable_header()->mutable_spec() = batch.spec();
    absl::Status s = session.Add(header);
    for (int i = 0; s.ok() && i < batch.frames_size(); ++i) {
      tif::v1::FitRequest r;
      *r.mutable_frame() = batch.frames(i);
      s = session.Add(r);
    }
    if (!s.ok()) return Reply(res, s, nullptr);
    auto detector = fits_->FitOnPool(
        session, fits_->ClientOf(req.get_header_value("Authorization"), req.remote_addr));
    Reply(res, detector.status(), detector.ok() ? &*detector : nullptr);
  });
  http_->Post(agent_path + ":score", [this](const httplib::Request& req, httplib::Response& res) {
    if (auto s = Authorize(req, req.matches[1]); !s.ok()) return Reply(res, s, nullptr);
    tif::v1::ScoreRequest r;
    absl::Status s = ParseJson(req.body, &r);
    if (s.ok()) s = BindTarget(r, req.matches[1], req.matches[2]);
    if (!s.ok()) return Reply(res, s, nullptr);
    auto out = core_->Score(r);
    Reply(res, out.status(), out.ok() ? &*out : nullptr);
  });
  http_->Post(agent_path + ":filter", [this](const httplib::Request& req, httplib::Response& res) {
    if (auto s = Authorize(req, req.matches[1]); !s.ok()) return Reply(res, s, nullptr);
    tif::v1::FilterRequest r;
    absl::Status s = ParseJson(req.body, &r);
    if (s.ok()) s = BindTarget(r, req.matches[1], req.matches[2]);
    if (!s.ok()) return Reply(res, s, nullptr);
    auto out = core_->Filter(r);
    Reply(res, out.status(), out.ok() ? &*out : nullptr);
  });
  http_->Post(agent_path + ":reset", [this](const httplib::Request& req, httplib::Response& res) {
    if (auto s = Authorize(req, req.matches[1]); !s.ok()) return Reply(res, s, nullptr);
    tif::v1::ResetAgentRequest r;
    absl::Status s = ParseJson(req.body, &r);
    if (s.ok()) s = BindTarget(r, req.matches[1], req.matches[2]);
    if (s.ok()) s = core_->ResetAgent(r);
    Reply(res, s, nullptr);
  });
  http_->Get(agent_path, [this](const httplib::Request& req, httplib::Response& res) {
    if (auto s = Authorize(req, req.matches[1]); !s.ok()) return Reply(res, s, nullptr);
    tif::v1::GetDetectorRequest r;
    r.set_swarm(req.matches[1]);
    r.set_agent(req.matches[2]);
    auto out = core_->GetDetector(r);
    Reply(res, out.status(), out.ok() ? &*out : nullptr);
  });
  http_->Delete(agent_path, [this](const httplib::Request& req, httplib::Response& res) {
    if (auto s = Authorize(req, req.matches[1]); !s.ok()) return Reply(res, s, nullptr);
    tif::v1::DeleteDetectorRequest r;
    r.set_swarm(req.matches[1]);
    r.set_agent(req.matches[2]);
    Reply(res, fits_->DeleteAndCommit(r), nullptr);
  });
  http_->Get(R"(/v1/swarms/([^/:]+)/agents)",
             [this](const httplib::Request& req, httplib::Response& res) {
               if (auto s = Authorize(req, req.matches[1]); !s.ok()) {
                 return Reply(res, s, nullptr);
               }
               tif::v1::ListDetectorsRequest r;
               r.set_swarm(req.matches[1]);
               auto out = core_->ListDetectors(r);
               Reply(res, out.status(), out.ok() ? &*out : nullptr);
             });
  http_->Get("/v1/detectors", [this](const httplib::Request& req, httplib::Response& res) {
    tif::v1::ListDetectorsRequest r;
    if (req.has_param("swarm")) r.set_swarm(req.get_param_value("swarm"));
    if (auto s = Authorize(req, r.swarm()); !s.ok()) return Reply(res, s, nullptr);
    auto out = core_->ListDetectors(r);
    Reply(res, out.status(), out.ok() ? &*out : nullptr);
  });
  http_->Post(R"(/v1/swarms/([^/:]+):streamStep)",
              [this](const httplib::Request& req, httplib::Response& res) {
                if (auto s = Authorize(req, req.matches[1]); !s.ok()) {
                  return Reply(res, s, nullptr);
                }
                tif::v1::StreamFilterRequest r;
                absl::Status s = ParseJson(req.body, &r);
                if (s.ok() && !r.swarm().empty() && r.swarm() != req.matches[1].str()) {
                  s = absl::InvalidArgumentError("the body names another swarm than the path");
                }
                if (!s.ok()) return Reply(res, s, nullptr);
                r.set_swarm(req.matches[1]);
                auto out = core_->StreamStep(r);
                Reply(res, out.status(), out.ok() ? &*out : nullptr);
              });
  http_->Get("/healthz", [this](const httplib::Request&, httplib::Response& res) {
    const bool serving = serving_.load();
    res.status = serving ? 200 : 503;
    res.set_content(serving ? R"({"status":"SERVING"})" : R"({"status":"NOT_SERVING"})",
                    "application/json");
  });
  http_->set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    absl::Status s = res.status == 404
                         ? absl::NotFoundError(absl::StrCat("no route for ", req.method, " ",
                                                            req.path))
                     : res.status == 413
                         ? absl::InvalidArgumentError("request body exceeds the server's limit")
                         : absl::InvalidArgumentError(absl::StrCat("HTTP error ", res.status));
    const int code = res.status;
    Reply(res, s, nullptr);
    res.status = code;
  });
}

absl::StatusOr<int> RestServer::Start(const std::string& host, int port) {
  if (!http_->is_valid()) {
    return absl::UnavailableError("REST server cannot start: the TLS certificate or key did not load");
  }
  const int bound = port == 0 ? http_->bind_to_any_port(host) : (http_->bind_to_port(host, port) ? port : -1);
  if (bound <= 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", host, ":", port, " (REST)"));
  }
  thread_ = std::thread([this] { http_->listen_after_bind(); });
  return bound;
}

void RestServer::Stop() {
  if (http_) http_->stop();
  if (thread_.joinable()) thread_.join();
}

}  // namespace tif::server
