// The strict HTTP/1.1 request parser that reads each connection's bytes before evhttp does
// (server/http_server.cc). evhttp 2.1 answers what it cannot parse with its own HTML pages, has
// no hook to change them, and reads some framings differently from RFC 7230 (a chunk extension
// is a 413, "Transfer-Encoding: gzip" is read as a Content-Length body, a GET's body is read as
// the next request). So every byte passes this parser first: it refuses, with the status the RFC
// gives, everything evhttp would answer itself or misread, and passes on only a canonical form
// evhttp parses the same way (whole validated heads, chunk lines without extensions, no
// trailers). A refused request is replaced by a stand-in that evhttp delivers in its place, so
// the refusal is answered in order after the connection's earlier requests, by the server's
// handler, in the API's JSON error shape (server/http_error.h).
//
// Refused (and why): a request line that is not "METHOD TARGET HTTP/1.x" (400; HTTP/0.9 and
// other versions 505); methods other than GET, HEAD, POST, PUT, PATCH, DELETE, OPTIONS (501:
// TRACE and CONNECT included); a target with control bytes or that evhttp's URI parser refuses
// (400); a head past max_header_bytes or max_header_lines (431); a header line without a colon
// or name, with control bytes, or folded (400); a Content-Length that is not digits, or two that
// differ (400); Content-Length with Transfer-Encoding (400, RFC 7230 3.3.3); a transfer coding
// other than chunked (501); an Expect other than 100-continue (417); a body on GET, HEAD,
// DELETE or OPTIONS (400); a body past the request's limit, from its Content-Length before the
// body is read, or from a chunk size before the chunk is (413); a malformed chunk (400).
// Tolerated: empty lines before a request line, LF without CR, chunk extensions and trailers
// (both dropped), a POST without a length (passed on with "Content-Length: 0").
#ifndef TIF_SERVER_HTTP_FRAMING_H_
#define TIF_SERVER_HTTP_FRAMING_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

struct evbuffer;

namespace tif::server {

struct FramingLimits {
  size_t max_header_bytes = 64u << 10;  // the request line and headers, line ends included
  size_t max_header_lines = 100;        // the request line and headers
  // The largest body a request may carry, from its method and request target (as sent: not
  // percent-decoded, with its query).
  std::function<size_t(absl::string_view method, absl::string_view target)> body_limit;
};

// A refused request: the answer, and which of the connection's requests it answers (counted
// from 0 in the order the parser passed them on, which is the order evhttp delivers them).
struct FramingRefusal {
  int http_status = 400;
  absl::Status status;
  int64_t request = 0;
};

// One connection's request stream. Not thread-safe: used on the connection's loop thread.
class RequestFraming {
 public:
  explicit RequestFraming(const FramingLimits* limits);  // not owned; must outlive this
  ~RequestFraming();
  RequestFraming(const RequestFraming&) = delete;
  RequestFraming& operator=(const RequestFraming&) = delete;

  // Takes every byte of `raw` and appends to `out` what evhttp may read. After a refusal the
  // refused request's stand-in (or the end of its chunked body) has been appended, once, and
  // every later byte is dropped: the connection answers the refusal and closes.
  void Feed(evbuffer* raw, evbuffer* out);

  // Requests (and stand-ins) passed on so far.
  int64_t requests() const { return requests_; }
  const std::optional<FramingRefusal>& refusal() const { return refusal_; }

 private:
  enum class State { kHead, kBody, kChunkSize, kChunkData, kChunkEnd, kTrailers, kRefused };
  enum class Line { kComplete, kPartial, kTooLong };
  // What the head says about the body.
  struct Head {
    std::string method;
    std::string target;
    std::optional<uint64_t> content_length;
    int transfer_encodings = 0;
    std::string transfer_encoding;
    std::string expect;
  };

  bool Step(evbuffer* out);  // false when more bytes are needed
  bool StepHead(evbuffer* out);
  bool StepChunkSize(evbuffer* out);
  bool StepChunkEnd(evbuffer* out);
  bool StepTrailer(evbuffer* out);
  bool PassBody(evbuffer* out);
  // Moves the bytes of the next line (at most `max_bytes` with its end) out of pending_; the
  // line without its LF or CRLF, and its length as sent.
  Line TakeLine(size_t max_bytes, std::string* line, size_t* raw_size);
  absl::Status ParseRequestLine(const std::string& line, int* http_status);
  absl::Status ParseHeader(const std::string& line, bool record);
  void FinishHead(evbuffer* out);
  void FinishRequest();
  void Refuse(int http_status, absl::Status status, evbuffer* out);

  const FramingLimits* limits_;
  State state_ = State::kHead;
  evbuffer* pending_;      // bytes received and not yet parsed
  std::string partial_;    // the start of a line whose end has not come
  std::string head_;       // the current head as it will be passed on
  size_t head_bytes_ = 0;  // bytes of the current head (or trailers) as sent
  size_t head_lines_ = 0;  // lines of the current head (or trailers)
  Head head_info_;
  uint64_t remaining_ = 0;  // bytes of the body (or chunk) still to pass on
  uint64_t body_limit_ = 0;
  uint64_t body_bytes_ = 0;  // of the current chunked body
  int64_t requests_ = 0;
  std::optional<FramingRefusal> refusal_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_HTTP_FRAMING_H_
