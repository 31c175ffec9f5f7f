#include "server/http_server.h"

#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/bufferevent_ssl.h>
#include <event2/event.h>
#include <event2/http.h>
#include <event2/keyvalq_struct.h>
#include <event2/thread.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <future>
#include <mutex>
#include <unordered_map>
#include <unordered_set>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "server/http_error.h"
#include "server/http_framing.h"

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
    case 415: return "Unsupported Media Type";
    case 417: return "Expectation Failed";
    case 429: return "Too Many Requests";
    case 431: return "Request Header Fields Too Large";
    case 499: return "Client Closed Request";
    case 500: return "Internal Server Error";
    case 501: return "Not Implemented";
    case 503: return "Service Unavailable";
    case 504: return "Gateway Timeout";
    case 505: return "HTTP Version Not Supported";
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

timeval ToTimeval(double seconds) {
  timeval tv;
  tv.tv_sec = static_cast<time_t>(seconds);
  tv.tv_usec = static_cast<suseconds_t>(std::fmod(seconds, 1.0) * 1e6);
  return tv;
}

// The request a handler sees: evhttp's, its path percent-decoded. False when the URI does not
// parse (the framing parser checked it with the same URI parser: a last defence).
bool ToHttpRequest(evhttp_request* req, HttpRequest& request) {
  request.method = MethodName(evhttp_request_get_command(req));
  const evhttp_uri* uri = evhttp_request_get_evhttp_uri(req);
  const char* path = uri != nullptr ? evhttp_uri_get_path(uri) : nullptr;
  if (path == nullptr) return false;
  size_t decoded_size = 0;
  char* decoded = evhttp_uridecode(path, 0, &decoded_size);
  if (decoded != nullptr) {
    request.path.assign(decoded, decoded_size);
    std::free(decoded);
  }
  if (const char* query = evhttp_uri_get_query(uri); query != nullptr) request.query = query;
  const evkeyvalq* headers = evhttp_request_get_input_headers(req);
  for (const evkeyval* h = headers->tqh_first; h != nullptr; h = h->next.tqe_next) {
    request.headers.emplace_back(h->key, h->value);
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
  return true;
}

}  // namespace

struct HttpServer::Loop {
  // One accepted connection: its bytes pass the framing parser (server/http_framing.h) on
  // their way from the socket to evhttp. The parser runs in a callback on the bufferevent's
  // input buffer, which libevent calls as bytes are appended to the buffer and before the
  // bufferevent tells evhttp there is something to read: it takes the fresh bytes out and
  // puts back what evhttp may read. Owned by `connections`; destroyed when evhttp closes the
  // connection.
  struct Connection {
    Connection(Loop* l, bufferevent* b) : loop(l), bev(b), framing(&l->framing) {}
    ~Connection() {
      evbuffer_free(raw);
      evbuffer_free(earlier);
    }
    Loop* loop;
    bufferevent* bev;
    evbuffer_cb_entry* entry = nullptr;
    RequestFraming framing;
    evbuffer* raw = evbuffer_new();      // fresh bytes on their way to the parser
    evbuffer* earlier = evbuffer_new();  // passed-on bytes evhttp has not read yet
    bool passing = false;                // the parser is appending to the input buffer
    int64_t delivered = 0;               // requests evhttp handed to OnRequest
  };
  // A refused connection's socket, read and dropped for a while after evhttp closed it: a
  // client still sending the refused request then reads the answer instead of a reset
  // (closing a socket with unread bytes resets the connection, and the reset can destroy the
  // answer before the client reads it).
  struct Linger {
    Loop* loop;
    evutil_socket_t fd;
    event* ev = nullptr;
    timeval deadline{};
  };

  event_base* base = nullptr;
  evhttp* http = nullptr;
  event* wake = nullptr;
  event* attach = nullptr;
  SSL_CTX* tls = nullptr;
  std::weak_ptr<Loop>* self = nullptr;  // the request callback's argument
  HttpHandler* handler = nullptr;
  std::thread::id thread_id;
  FramingLimits framing;
  double linger_seconds = 2;
  // Loop thread only.
  std::unordered_map<bufferevent*, std::unique_ptr<Connection>> connections;
  std::vector<Connection*> unattached;  // created, not yet told when they close
  std::unordered_set<Linger*> lingering;

  std::mutex mu;
  bool stopped = false;  // guarded by mu
  // Answers from other threads, sent by the loop thread. Guarded by mu.
  std::vector<std::pair<evhttp_request*, HttpResponse>> outbox;

  ~Loop() { Free(); }
  void Free() {
    if (http != nullptr) evhttp_free(http);  // closes every connection (OnClose for each)
    for (Connection* c : unattached) {
      bufferevent* bev = c->bev;
      Detach(c);
      bufferevent_decref(bev);
    }
    unattached.clear();
    while (!lingering.empty()) EndLinger(*lingering.begin());
    if (wake != nullptr) event_free(wake);
    if (attach != nullptr) event_free(attach);
    if (base != nullptr) event_base_free(base);
    if (tls != nullptr) SSL_CTX_free(tls);
    delete self;
    self = nullptr;
    http = nullptr;
    wake = nullptr;
    attach = nullptr;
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

  static void OnRequest(evhttp_request* req, void* arg) {
    std::shared_ptr<Loop> loop = static_cast<std::weak_ptr<Loop>*>(arg)->lock();
    if (loop == nullptr) return;
    // The framing parser's refusals come back here in their stand-ins' places. The
    // connection's answer closes it (its framing can no longer be trusted).
    evhttp_connection* evcon = evhttp_request_get_connection(req);
    const auto it = evcon == nullptr
                        ? loop->connections.end()
                        : loop->connections.find(evhttp_connection_get_bufferevent(evcon));
    if (it != loop->connections.end()) {
      Connection& c = *it->second;
      const int64_t request = c.delivered++;
      const auto& refusal = c.framing.refusal();
      if (refusal.has_value() && refusal->request == request) {
        return Send(req, ErrorResponse(refusal->status, refusal->http_status), true);
      }
    }
    HttpRequest request;
    if (!ToHttpRequest(req, request)) {
      return Send(req, ErrorResponse(absl::InvalidArgumentError("the request URI does not parse")),
                  true);
    }
    (*loop->handler)(std::move(request), ResponderFor(loop, req));
  }

  // evhttp's bufferevent for a new connection, with the framing parser on its input.
  static bufferevent* NewConnection(event_base* base, void* arg) {
    auto* loop = static_cast<Loop*>(arg);
    bufferevent* bev =
        loop->tls != nullptr
            ? bufferevent_openssl_socket_new(base, -1, SSL_new(loop->tls),
                                             BUFFEREVENT_SSL_ACCEPTING, BEV_OPT_CLOSE_ON_FREE)
            : bufferevent_socket_new(base, -1, 0);  // as evhttp's own: evhttp closes the fd
    if (bev == nullptr) return nullptr;
    auto connection = std::make_unique<Connection>(loop, bev);
    Connection* c = connection.get();
    c->entry = evbuffer_add_cb(bufferevent_get_input(bev), &OnInput, c);
    loop->connections.emplace(bev, std::move(connection));
    // evhttp makes its connection object after this returns; OnAttach, activated now and so
    // run before any I/O of the connection, asks it to call OnClose. Until then the reference
    // keeps the bufferevent alive even if evhttp dropped the connection at once.
    bufferevent_incref(bev);
    loop->unattached.push_back(c);
    event_active(loop->attach, 0, 0);
    return bev;
  }

  static void OnAttach(evutil_socket_t, short, void* arg) {
    auto* loop = static_cast<Loop*>(arg);
    std::vector<Connection*> ready;
    ready.swap(loop->unattached);
    for (Connection* c : ready) {
      bufferevent* bev = c->bev;
      bufferevent_event_cb event_cb = nullptr;
      void* evcon = nullptr;
      bufferevent_getcb(bev, nullptr, nullptr, &event_cb, &evcon);
      if (event_cb != nullptr && evcon != nullptr) {
        // evhttp's callbacks on its bufferevents take its connection object.
        evhttp_connection_set_closecb(static_cast<evhttp_connection*>(evcon), &OnClose, c);
      } else {
        loop->Detach(c);  // evhttp has freed the connection already
      }
      bufferevent_decref(bev);
    }
  }

  static void OnInput(evbuffer* input, const evbuffer_cb_info* info, void* arg) {
    auto* c = static_cast<Connection*>(arg);
    if (c->passing || info->n_added == 0) return;
    // Called after every change of the buffer: the fresh bytes are its last n_added.
    const size_t total = evbuffer_get_length(input);
    const size_t fresh = std::min(info->n_added, total);
    evbuffer_remove_buffer(input, c->earlier, total - fresh);
    evbuffer_add_buffer(c->raw, input);
    c->passing = true;
    evbuffer_add_buffer(input, c->earlier);
    c->framing.Feed(c->raw, input);
    c->passing = false;
  }

  // Called by evhttp before it frees or resets the connection, while the bufferevent lives.
  static void OnClose(evhttp_connection*, void* arg) {
    auto* c = static_cast<Connection*>(arg);
    if (c->framing.refusal().has_value()) c->loop->StartLinger(bufferevent_getfd(c->bev));
    c->loop->Detach(c);
  }

  void Detach(Connection* c) {
    evbuffer_remove_cb_entry(bufferevent_get_input(c->bev), c->entry);
    connections.erase(c->bev);
  }

  // Reads a duplicate of the socket evhttp is about to shut down and close; evhttp's shutdown
  // of the sending side still ends the answer with a FIN.
  void StartLinger(evutil_socket_t fd) {
    if (fd < 0) return;
    const evutil_socket_t copy = fcntl(fd, F_DUPFD_CLOEXEC, 0);
    if (copy < 0) return;
    auto* l = new Linger{this, copy};
    l->ev = event_new(base, copy, EV_READ | EV_PERSIST, &OnLinger, l);
    const timeval wait = ToTimeval(linger_seconds);
    event_base_gettimeofday_cached(base, &l->deadline);
    evutil_timeradd(&l->deadline, &wait, &l->deadline);
    lingering.insert(l);
    if (l->ev == nullptr || event_add(l->ev, &wait) != 0) EndLinger(l);
  }

  static void OnLinger(evutil_socket_t fd, short what, void* arg) {
    auto* l = static_cast<Linger*>(arg);
    char sink[16384];
    ssize_t n = -1;
    errno = EAGAIN;
    // Bounded per call so that one connection cannot hold the loop.
    for (int i = 0; i < 64 && (what & EV_READ) != 0; ++i) {
      n = recv(fd, sink, sizeof(sink), 0);
      if (n <= 0) break;
    }
    const bool more = n > 0 || errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    timeval now;
    event_base_gettimeofday_cached(l->loop->base, &now);
    if ((what & EV_TIMEOUT) != 0 || !more || evutil_timercmp(&now, &l->deadline, >)) {
      l->loop->EndLinger(l);
    }
  }

  void EndLinger(Linger* l) {
    lingering.erase(l);
    if (l->ev != nullptr) event_free(l->ev);
    evutil_closesocket(l->fd);
    delete l;
  }
};

HttpServer::HttpServer(HttpServerOptions options, HttpHandler handler)
    : options_(std::move(options)), handler_(std::move(handler)) {
  // Answers come from other threads (REST workers, the fit pool): libevent must lock its
  // structures. A client that goes away mid-answer must be an error on the write, not SIGPIPE
  // for the process.
  static std::once_flag threads;
  std::call_once(threads, [] {
    evthread_use_pthreads();
    std::signal(SIGPIPE, SIG_IGN);
  });
}

HttpServer::~HttpServer() { Stop(); }

namespace {

// The server's TLS context, or UNAVAILABLE naming the file that does not load.
absl::StatusOr<SSL_CTX*> TlsContext(const HttpServerOptions& options) {
  SSL_CTX* tls = SSL_CTX_new(TLS_server_method());
  const bool loaded =
      tls != nullptr && SSL_CTX_set_min_proto_version(tls, TLS1_2_VERSION) == 1 &&
      SSL_CTX_use_certificate_chain_file(tls, options.tls_cert_file.c_str()) == 1 &&
      SSL_CTX_use_PrivateKey_file(tls, options.tls_key_file.c_str(), SSL_FILETYPE_PEM) == 1 &&
      SSL_CTX_check_private_key(tls) == 1;
  if (!loaded) {
    ERR_clear_error();
    if (tls != nullptr) SSL_CTX_free(tls);
    return absl::UnavailableError(absl::StrCat("HTTPS: cannot load the certificate '",
                                               options.tls_cert_file, "' or its key '",
                                               options.tls_key_file, "'"));
  }
  if (!options.tls_client_ca_file.empty()) {
    if (SSL_CTX_load_verify_locations(tls, options.tls_client_ca_file.c_str(), nullptr) != 1) {
      ERR_clear_error();
      SSL_CTX_free(tls);
      return absl::UnavailableError(
          absl::StrCat("HTTPS: cannot load the client CA '", options.tls_client_ca_file, "'"));
    }
    SSL_CTX_set_verify(tls, SSL_VERIFY_PEER | SSL_VERIFY_FAIL_IF_NO_PEER_CERT, nullptr);
  }
  return tls;
}

// The port a listening socket is bound to (`fallback` when the socket cannot say).
int BoundPort(evutil_socket_t fd, int fallback) {
  sockaddr_storage address{};
  socklen_t length = sizeof(address);
  if (getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) return fallback;
  return address.ss_family == AF_INET6 ? ntohs(reinterpret_cast<sockaddr_in6*>(&address)->sin6_port)
                                       : ntohs(reinterpret_cast<sockaddr_in*>(&address)->sin_port);
}

}  // namespace

void HttpServer::ConfigureLimits(Loop& loop) const {
  loop.framing.max_header_bytes = options_.max_header_bytes;
  loop.framing.max_header_lines = options_.max_header_lines;
  loop.framing.body_limit = [max = options_.max_body_bytes, limit = options_.body_limit](
                                absl::string_view method, absl::string_view target) {
    return limit ? std::min(max, limit(method, target)) : max;
  };
  loop.linger_seconds = std::min(options_.timeout_seconds, 2.0);
  // evhttp's own limits are a backstop the framing parser keeps it from reaching (it counts a
  // head without its line ends; the parser may add a line to a head it passes on).
  evhttp_set_max_body_size(loop.http, static_cast<ev_ssize_t>(options_.max_body_bytes));
  evhttp_set_max_headers_size(loop.http, static_cast<ev_ssize_t>(options_.max_header_bytes + 1024));
  const timeval timeout = ToTimeval(options_.timeout_seconds);
  evhttp_set_timeout_tv(loop.http, &timeout);
  evhttp_set_allowed_methods(loop.http, EVHTTP_REQ_GET | EVHTTP_REQ_POST | EVHTTP_REQ_HEAD |
                                            EVHTTP_REQ_PUT | EVHTTP_REQ_DELETE |
                                            EVHTTP_REQ_OPTIONS | EVHTTP_REQ_PATCH);
}

absl::StatusOr<int> HttpServer::Start(const std::string& host, int port) {
  if (loop_ != nullptr) return absl::FailedPreconditionError("the HTTP server is already started");
  auto loop = std::make_shared<Loop>();
  loop->handler = &handler_;
  loop->base = event_base_new();
  loop->http = loop->base != nullptr ? evhttp_new(loop->base) : nullptr;
  if (loop->http == nullptr) return absl::InternalError("libevent: cannot create the HTTP server");
  loop->wake = event_new(loop->base, -1, 0, &Loop::OnWake, loop.get());
  loop->attach = event_new(loop->base, -1, 0, &Loop::OnAttach, loop.get());
  ConfigureLimits(*loop);
  if (!options_.tls_cert_file.empty()) {
    auto tls = TlsContext(options_);
    if (!tls.ok()) return tls.status();
    loop->tls = *tls;
  }
  evhttp_set_bevcb(loop->http, &Loop::NewConnection, loop.get());
  // libevent's listener sets SO_REUSEADDR only: a port another server holds fails to bind.
  evhttp_bound_socket* bound =
      evhttp_bind_socket_with_handle(loop->http, host.c_str(), static_cast<uint16_t>(port));
  if (bound == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", host, ":", port,
                                               " (HTTP): the port is taken or not allowed"));
  }
  const int bound_port = BoundPort(evhttp_bound_socket_get_fd(bound), port);
  // The request callback's argument is a weak reference to the Loop, freed with it.
  loop->self = new std::weak_ptr<Loop>(loop);
  evhttp_set_gencb(loop->http, &Loop::OnRequest, loop->self);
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
