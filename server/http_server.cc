#include "server/http_server.h"

#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/bufferevent_ssl.h>
#include <event2/event.h>
#include <event2/http.h>
#include <event2/keyvalq_struct.h>
#include <event2/thread.h>
#include <netinet/in.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <sys/socket.h>

#include <cmath>
#include <csignal>
#include <cstdlib>
#include <future>
#include <mutex>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace tif::server {

std::string HttpRequest::Header(absl::string_view name) const {
  for (const auto& [key, value] : headers) {
    if (absl::EqualsIgnoreCase(key, name)) return value;
  }
  return "";
}

bool HttpRequest::QueryParam(absl::string_view name, std::string& value) const {
  evkeyvalq params;
  params.tqh_first = nullptr;
  params.tqh_last = &params.tqh_first;
  if (evhttp_parse_query_str(query.c_str(), &params) != 0) {
    evhttp_clear_headers(&params);
    return false;
  }
  const char* found = evhttp_find_header(&params, std::string(name).c_str());
  if (found != nullptr) value = found;
  evhttp_clear_headers(&params);
  return found != nullptr;
}

namespace {

const char* Reason(int status) {
  switch (status) {
    case 200: return "OK";
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 403: return "Forbidden";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 409: return "Conflict";
    case 413: return "Payload Too Large";
    case 414: return "URI Too Long";
    case 429: return "Too Many Requests";
    case 499: return "Client Closed Request";
    case 500: return "Internal Server Error";
    case 501: return "Not Implemented";
    case 503: return "Service Unavailable";
    case 504: return "Gateway Timeout";
    default: return "Status";
  }
}

const char* MethodName(evhttp_cmd_type command) {
  switch (command) {
    case EVHTTP_REQ_GET: return "GET";
    case EVHTTP_REQ_POST: return "POST";
    case EVHTTP_REQ_HEAD: return "HEAD";
    case EVHTTP_REQ_PUT: return "PUT";
    case EVHTTP_REQ_DELETE: return "DELETE";
    case EVHTTP_REQ_OPTIONS: return "OPTIONS";
    case EVHTTP_REQ_TRACE: return "TRACE";
    case EVHTTP_REQ_CONNECT: return "CONNECT";
    case EVHTTP_REQ_PATCH: return "PATCH";
  }
  return "UNKNOWN";
}

void Send(evhttp_request* req, const HttpResponse& response, bool close) {
  evkeyvalq* out = evhttp_request_get_output_headers(req);
  evhttp_add_header(out, "Content-Type", response.content_type.c_str());
  if (close) evhttp_add_header(out, "Connection", "close");
  evbuffer* body = evbuffer_new();
  evbuffer_add(body, response.body.data(), response.body.size());
  // Safe after the client went away: libevent then only frees the request.
  evhttp_send_reply(req, response.status, Reason(response.status), body);
  evbuffer_free(body);
}

bufferevent* TlsBufferevent(event_base* base, void* context) {
  SSL* ssl = SSL_new(static_cast<SSL_CTX*>(context));
  return bufferevent_openssl_socket_new(base, -1, ssl, BUFFEREVENT_SSL_ACCEPTING,
                                        BEV_OPT_CLOSE_ON_FREE);
}

}  // namespace

struct HttpServer::Loop {
  event_base* base = nullptr;
  evhttp* http = nullptr;
  event* wake = nullptr;
  SSL_CTX* tls = nullptr;
  std::weak_ptr<Loop>* self = nullptr;  // the request callback's argument
  HttpHandler* handler = nullptr;
  std::thread::id thread_id;

  std::mutex mu;
  bool stopped = false;  // guarded by mu
  // Answers from other threads, sent by the loop thread. Guarded by mu.
  std::vector<std::pair<evhttp_request*, HttpResponse>> outbox;

  ~Loop() { Free(); }
  void Free() {
    if (http != nullptr) evhttp_free(http);  // closes every connection
    if (wake != nullptr) event_free(wake);
    if (base != nullptr) event_base_free(base);
    if (tls != nullptr) SSL_CTX_free(tls);
    delete self;
    self = nullptr;
    http = nullptr;
    wake = nullptr;
    base = nullptr;
    tls = nullptr;
  }

  // The responder of one request: sends at once on the loop thread, else queues and wakes it.
  static HttpResponder ResponderFor(const std::shared_ptr<Loop>& loop, evhttp_request* req) {
    return [loop, req](HttpResponse response) {
      if (std::this_thread::get_id() == loop->thread_id) {
        Send(req, response, false);
        return;
      }
      std::lock_guard<std::mutex> lock(loop->mu);
      if (loop->stopped) return;
      loop->outbox.emplace_back(req, std::move(response));
      event_active(loop->wake, 0, 0);
    };
  }

  static void OnWake(evutil_socket_t, short, void* arg) {
    auto* loop = static_cast<Loop*>(arg);
    std::vector<std::pair<evhttp_request*, HttpResponse>> ready;
    {
      std::lock_guard<std::mutex> lock(loop->mu);
      ready.swap(loop->outbox);
    }
    for (const auto& [req, response] : ready) Send(req, response, false);
  }
};

HttpServer::HttpServer(HttpServerOptions options, HttpHandler handler)
    : options_(std::move(options)), handler_(std::move(handler)) {
  // Answers come from the fit pool's threads: libevent must lock its structures. A client that
  // goes away mid-answer must be an error on the write, not SIGPIPE for the process.
  static std::once_flag threads;
  std::call_once(threads, [] {
    evthread_use_pthreads();
    std::signal(SIGPIPE, SIG_IGN);
  });
}

HttpServer::~HttpServer() { Stop(); }

absl::StatusOr<int> HttpServer::Start(const std::string& host, int port) {
  if (loop_ != nullptr) return absl::FailedPreconditionError("the HTTP server is already started");
  auto loop = std::make_shared<Loop>();
  loop->handler = &handler_;
  loop->base = event_base_new();
  loop->http = loop->base != nullptr ? evhttp_new(loop->base) : nullptr;
  if (loop->http == nullptr) return absl::InternalError("libevent: cannot create the HTTP server");
  loop->wake = event_new(loop->base, -1, 0, &Loop::OnWake, loop.get());
  evhttp_set_max_body_size(loop->http, static_cast<ev_ssize_t>(options_.max_body_bytes));
  // An oversized body is read and dropped after the 413, so a client still writing it gets the
  // answer instead of a reset connection.
  evhttp_set_flags(loop->http, EVHTTP_SERVER_LINGERING_CLOSE);
  evhttp_set_max_headers_size(loop->http, static_cast<ev_ssize_t>(options_.max_header_bytes));
  timeval timeout;
  timeout.tv_sec = static_cast<time_t>(options_.timeout_seconds);
  timeout.tv_usec = static_cast<suseconds_t>(
      std::fmod(options_.timeout_seconds, 1.0) * 1e6);
  evhttp_set_timeout_tv(loop->http, &timeout);
  evhttp_set_allowed_methods(loop->http, EVHTTP_REQ_GET | EVHTTP_REQ_POST | EVHTTP_REQ_HEAD |
                                             EVHTTP_REQ_PUT | EVHTTP_REQ_DELETE |
                                             EVHTTP_REQ_OPTIONS | EVHTTP_REQ_PATCH);
  if (!options_.tls_cert_file.empty()) {
    loop->tls = SSL_CTX_new(TLS_server_method());
    const bool loaded =
        loop->tls != nullptr && SSL_CTX_set_min_proto_version(loop->tls, TLS1_2_VERSION) == 1 &&
        SSL_CTX_use_certificate_chain_file(loop->tls, options_.tls_cert_file.c_str()) == 1 &&
        SSL_CTX_use_PrivateKey_file(loop->tls, options_.tls_key_file.c_str(),
                                    SSL_FILETYPE_PEM) == 1 &&
        SSL_CTX_check_private_key(loop->tls) == 1;
    if (!loaded) {
      ERR_clear_error();
      return absl::UnavailableError(absl::StrCat("HTTPS: cannot load the certificate '",
                                                 options_.tls_cert_file, "' or its key '",
                                                 options_.tls_key_file, "'"));
    }
    if (!options_.tls_client_ca_file.empty()) {
      if (SSL_CTX_load_verify_locations(loop->tls, options_.tls_client_ca_file.c_str(),
                                        nullptr) != 1) {
        ERR_clear_error();
        return absl::UnavailableError(absl::StrCat("HTTPS: cannot load the client CA '",
                                                   options_.tls_client_ca_file, "'"));
      }
      SSL_CTX_set_verify(loop->tls, SSL_VERIFY_PEER | SSL_VERIFY_FAIL_IF_NO_PEER_CERT, nullptr);
    }
    evhttp_set_bevcb(loop->http, &TlsBufferevent, loop->tls);
  }
  // libevent's listener sets SO_REUSEADDR only: a port another server holds fails to bind.
  evhttp_bound_socket* bound =
      evhttp_bind_socket_with_handle(loop->http, host.c_str(), static_cast<uint16_t>(port));
  if (bound == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", host, ":", port,
                                               " (HTTP): the port is taken or not allowed"));
  }
  sockaddr_storage address{};
  socklen_t length = sizeof(address);
  int bound_port = port;
  if (getsockname(evhttp_bound_socket_get_fd(bound), reinterpret_cast<sockaddr*>(&address),
                  &length) == 0) {
    bound_port = address.ss_family == AF_INET6
                     ? ntohs(reinterpret_cast<sockaddr_in6*>(&address)->sin6_port)
                     : ntohs(reinterpret_cast<sockaddr_in*>(&address)->sin_port);
  }
  // The callback's argument is a weak reference to the Loop, freed with it.
  struct Callback {
    static void OnRequest(evhttp_request* req, void* arg) {
      auto* holder = static_cast<std::weak_ptr<Loop>*>(arg);
      std::shared_ptr<Loop> loop = holder->lock();
      if (loop == nullptr) return;
      HttpRequest request;
      request.method = MethodName(evhttp_request_get_command(req));
      const evhttp_uri* uri = evhttp_request_get_evhttp_uri(req);
      const char* path = uri != nullptr ? evhttp_uri_get_path(uri) : nullptr;
      if (path == nullptr) {
        Send(req, {400, R"({"code":"INVALID_ARGUMENT","message":"the request URI does not parse"})"},
             true);
        return;
      }
      size_t decoded_size = 0;
      char* decoded = evhttp_uridecode(path, 0, &decoded_size);
      if (decoded != nullptr) {
        request.path.assign(decoded, decoded_size);
        std::free(decoded);
      }
      if (const char* query = evhttp_uri_get_query(uri); query != nullptr) request.query = query;
      int content_lengths = 0;
      std::string content_length;
      bool conflicting = false, chunked = false;
      const evkeyvalq* headers = evhttp_request_get_input_headers(req);
      for (const evkeyval* h = headers->tqh_first; h != nullptr; h = h->next.tqe_next) {
        if (absl::EqualsIgnoreCase(h->key, "Content-Length")) {
          if (content_lengths++ == 0) {
            content_length = h->value;
          } else if (content_length != h->value) {
            conflicting = true;
          }
        }
        if (absl::EqualsIgnoreCase(h->key, "Transfer-Encoding")) chunked = true;
        request.headers.emplace_back(h->key, h->value);
      }
      if (conflicting || (chunked && content_lengths > 0)) {
        // RFC 7230 3.3.3: the message framing is ambiguous; the connection cannot be reused.
        Send(req,
             {400, conflicting
                       ? R"({"code":"INVALID_ARGUMENT","message":"conflicting Content-Length headers"})"
                       : R"({"code":"INVALID_ARGUMENT","message":"both Content-Length and Transfer-Encoding"})"},
             true);
        return;
      }
      evbuffer* body = evhttp_request_get_input_buffer(req);
      const size_t body_size = evbuffer_get_length(body);
      request.body.resize(body_size);
      if (body_size > 0) evbuffer_copyout(body, request.body.data(), body_size);
      if (evhttp_connection* connection = evhttp_request_get_connection(req)) {
        char* peer = nullptr;
        uint16_t peer_port = 0;
        evhttp_connection_get_peer(connection, &peer, &peer_port);
        if (peer != nullptr) request.remote_address = peer;
      }
      (*loop->handler)(request, Loop::ResponderFor(loop, req));
    }
  };
  loop->self = new std::weak_ptr<Loop>(loop);
  evhttp_set_gencb(loop->http, &Callback::OnRequest, loop->self);
  loop_ = loop;
  std::promise<void> running;
  auto started = running.get_future();
  thread_ = std::thread([loop, &running] {
    loop->thread_id = std::this_thread::get_id();
    running.set_value();
    event_base_loop(loop->base, EVLOOP_NO_EXIT_ON_EMPTY);
  });
  started.wait();
  return bound_port;
}

void HttpServer::Stop() {
  if (loop_ == nullptr) return;
  {
    std::lock_guard<std::mutex> lock(loop_->mu);
    loop_->stopped = true;
  }
  event_base_loopbreak(loop_->base);
  if (thread_.joinable()) thread_.join();
  loop_->Free();
  loop_.reset();
}

}  // namespace tif::server
