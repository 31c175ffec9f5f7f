// An HTTP/1.1 server on libevent's evhttp (Debian's libevent-dev), as TensorFlow Serving's
// HTTP front end is built. One event-loop thread owns every connection, so an idle or slow
// connection costs a socket and its buffers, never a thread: a thousand idle keep-alive
// connections do not delay the next request. Requests on one connection are answered in order
// (pipelining). The loop enforces a timeout on reading a request and on writing an answer.
//
// Every byte a client sends passes a strict RFC 7230 parser before evhttp reads it
// (server/http_framing.h, which lists what it refuses): malformed request lines and headers
// (400), unsupported methods, transfer codings and versions (501, 505), heads past
// max_header_bytes or max_header_lines (431), bodies past the request's limit (413, from the
// Content-Length or chunk size, before the body is read), ambiguous framing such as conflicting
// Content-Length headers or Content-Length with Transfer-Encoding (400). Each refusal is
// answered in the API's JSON error shape (server/http_error.h), in order after the
// connection's earlier requests, and closes the connection; what the client still sends is
// read and dropped for a moment so that it reads the answer rather than a reset. evhttp's own
// error pages (HTML) are never sent.
//
// Handlers run on the loop thread and must not block: a handler with slow work hands the request
// (its own, moved in) to another thread and answers through its responder from there, later.
// The request stays valid until it is answered: evhttp reads nothing more from a connection
// while its request waits for an answer, so a client that goes away is noticed only when the
// answer is written, and then the answer is dropped.
#ifndef TIF_SERVER_HTTP_SERVER_H_
#define TIF_SERVER_HTTP_SERVER_H_

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace tif::server {

struct HttpRequest {
  std::string method;  // "GET", "POST", "DELETE", ...
  std::string path;    // percent-decoded
  std::string query;   // raw, without '?'
  std::string body;
  std::string remote_address;  // the peer's IP address
  std::vector<std::pair<std::string, std::string>> headers;

  // The first header of that name (case-insensitive), empty when absent.
  std::string Header(absl::string_view name) const;
  // A query parameter's percent-decoded value; false when absent.
  bool QueryParam(absl::string_view name, std::string& value) const;
};

struct HttpResponse {
  int status = 200;
  std::string body;
  std::string content_type = "application/json";
};

// Answers one request. Call it exactly once, from any thread; an answer to a client that has
// gone (or to a server that has stopped) is dropped.
using HttpResponder = std::function<void(HttpResponse)>;
// Gets the request by value, so that a handler can move it (a body of megabytes) to the thread
// that answers it.
using HttpHandler = std::function<void(HttpRequest, HttpResponder)>;

struct HttpServerOptions {
  size_t max_body_bytes = 64u << 20;
  size_t max_header_bytes = 64u << 10;  // the request line and headers together
  size_t max_header_lines = 100;        // the request line and headers
  // The largest body a request may carry, from its method and request target (as sent: not
  // percent-decoded, with its query), capped at max_body_bytes; unset: max_body_bytes for every
  // request. Called on the loop thread with each request's head: must be quick.
  std::function<size_t(absl::string_view method, absl::string_view target)> body_limit;
  // Reading a whole request (a slow or idle client, a body shorter than its Content-Length)
  // and writing an answer; an idle keep-alive connection is closed after it too.
  double timeout_seconds = 10;
  // HTTPS when set; a client CA requires client certificates (mutual TLS).
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
};

class HttpServer {
 public:
  HttpServer(HttpServerOptions options, HttpHandler handler);
  ~HttpServer();  // Stop()
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Binds host:port (0: a free port; never SO_REUSEPORT, so a taken port is an error) and
  // starts the loop thread. The bound port, or UNAVAILABLE naming the address or the TLS file.
  absl::StatusOr<int> Start(const std::string& host, int port);
  // Closes the listener and every connection and joins the loop thread. Requests still being
  // answered elsewhere get no answer. Idempotent.
  void Stop();

 private:
  struct Loop;  // libevent state, owned by the loop thread once started
  void ConfigureLimits(Loop& loop) const;
  HttpServerOptions options_;
  HttpHandler handler_;
  std::shared_ptr<Loop> loop_;
  std::thread thread_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_HTTP_SERVER_H_
