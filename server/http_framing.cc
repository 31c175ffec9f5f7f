#include "server/http_framing.h"

#include <event2/buffer.h>
#include <event2/http.h>

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <limits>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace tif::server {
namespace {

// A chunk-size line is a hexadecimal number and extensions this server ignores.
constexpr size_t kMaxChunkLineBytes = 4096;

// RFC 7230 3.2.6.
bool IsTokenChar(char c) {
  return absl::ascii_isalnum(static_cast<unsigned char>(c)) ||
         absl::string_view("!#$%&'*+-.^_`|~").find(c) != absl::string_view::npos;
}

bool IsToken(absl::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), IsTokenChar);
}

// Field values may hold tabs and any byte but the controls (obs-text included).
bool IsFieldValue(absl::string_view s) {
  return std::all_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u == '\t' || (u >= 0x20 && u != 0x7f);
  });
}

// Optional whitespace around a field value is spaces and tabs only (RFC 7230 3.2.3).
absl::string_view TrimSpaces(absl::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// Request bytes quoted in a message: bounded, and without bytes a reader could mistake.
std::string Quote(absl::string_view s) {
  std::string out(s.substr(0, 64));
  for (char& c : out) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u >= 0x7f) c = '?';
  }
  return absl::StrCat("'", out, s.size() > 64 ? "...'" : "'");
}

bool MethodMayHaveBody(absl::string_view method) {
  return method == "POST" || method == "PUT" || method == "PATCH";
}

// The methods evhttp serves here; it has no others but TRACE and CONNECT, which no route uses.
bool IsServedMethod(absl::string_view method) {
  for (const char* m : {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}) {
    if (method == m) return true;
  }
  return false;
}

// Digits only, as RFC 7230 3.3.2 has it (evhttp would also take "+5" or " 5"); saturates.
std::optional<uint64_t> ParseLength(absl::string_view s) {
  if (s.empty()) return std::nullopt;
  uint64_t n = 0;
  for (char c : s) {
    if (!absl::ascii_isdigit(static_cast<unsigned char>(c))) return std::nullopt;
    const uint64_t digit = static_cast<uint64_t>(c - '0');
    n = n > (std::numeric_limits<uint64_t>::max() - digit) / 10
            ? std::numeric_limits<uint64_t>::max()
            : n * 10 + digit;
  }
  return n;
}

absl::Status Invalid(absl::string_view message) { return absl::InvalidArgumentError(message); }

// Origin-form, absolute-form or "*", without control bytes (a NUL would end the target where
// evhttp's C strings end), and parsed by the same URI parser evhttp then uses.
absl::Status CheckTarget(absl::string_view target) {
  for (size_t i = 0; i < target.size(); ++i) {
    const auto u = static_cast<unsigned char>(target[i]);
    if (u < 0x20 || u == 0x7f) {
      char byte[8];
      std::snprintf(byte, sizeof(byte), "0x%02x", u);
      return Invalid(
          absl::StrCat("the request target has the control byte ", byte, " at offset ", i));
    }
  }
  if (!absl::StartsWith(target, "/") && target != "*" &&
      !absl::StartsWithIgnoreCase(target, "http://") &&
      !absl::StartsWithIgnoreCase(target, "https://")) {
    return Invalid(absl::StrCat("the request target ", Quote(target),
                                " is neither a path ('/...') nor an http URI"));
  }
  evhttp_uri* uri =
      evhttp_uri_parse_with_flags(std::string(target).c_str(), EVHTTP_URI_NONCONFORMANT);
  if (uri == nullptr) {
    return Invalid(absl::StrCat("the request target ", Quote(target), " is not a valid URI"));
  }
  evhttp_uri_free(uri);
  return absl::OkStatus();
}

absl::Status TooLarge(absl::string_view message) { return absl::ResourceExhaustedError(message); }

}  // namespace

RequestFraming::RequestFraming(const FramingLimits* limits)
    : limits_(limits), pending_(evbuffer_new()) {}

RequestFraming::~RequestFraming() { evbuffer_free(pending_); }

void RequestFraming::Feed(evbuffer* raw, evbuffer* out) {
  if (state_ != State::kRefused) {
    evbuffer_add_buffer(pending_, raw);
    while (state_ != State::kRefused && evbuffer_get_length(pending_) > 0 && Step(out)) {
    }
  }
  if (state_ == State::kRefused) {
    evbuffer_drain(raw, evbuffer_get_length(raw));
    evbuffer_drain(pending_, evbuffer_get_length(pending_));
  }
}

bool RequestFraming::Step(evbuffer* out) {
  switch (state_) {
    case State::kHead:
      return StepHead(out);
    case State::kBody:
    case State::kChunkData:
      return PassBody(out);
    case State::kChunkSize:
      return StepChunkSize(out);
    case State::kChunkEnd:
      return StepChunkEnd(out);
    case State::kTrailers:
      return StepTrailer(out);
    case State::kRefused:
      return false;
  }
  return false;
}

RequestFraming::Line RequestFraming::TakeLine(size_t max_bytes, std::string* line,
                                              size_t* raw_size) {
  const evbuffer_ptr lf = evbuffer_search(pending_, "\n", 1, nullptr);
  const size_t n = lf.pos < 0 ? evbuffer_get_length(pending_) : static_cast<size_t>(lf.pos) + 1;
  if (partial_.size() + n > max_bytes) return Line::kTooLong;
  const size_t old = partial_.size();
  partial_.resize(old + n);
  evbuffer_remove(pending_, partial_.data() + old, n);
  if (lf.pos < 0) return Line::kPartial;
  *raw_size = partial_.size();
  partial_.pop_back();
  if (!partial_.empty() && partial_.back() == '\r') partial_.pop_back();
  line->swap(partial_);
  partial_.clear();
  return Line::kComplete;
}

bool RequestFraming::StepHead(evbuffer* out) {
  std::string line;
  size_t raw_size = 0;
  switch (TakeLine(limits_->max_header_bytes - head_bytes_, &line, &raw_size)) {
    case Line::kPartial:
      return false;
    case Line::kTooLong:
      Refuse(431,
             TooLarge(absl::StrCat("the request line and headers are longer than this "
                                   "server's limit of ",
                                   limits_->max_header_bytes, " bytes")),
             out);
      return true;
    case Line::kComplete:
      break;
  }
  head_bytes_ += raw_size;
  // RFC 7230 3.5: an empty line before a request line is ignored.
  if (head_lines_ == 0 && line.empty()) return true;
  if (head_lines_ > 0 && line.empty()) {
    FinishHead(out);
    return true;
  }
  if (++head_lines_ > limits_->max_header_lines) {
    Refuse(431,
           TooLarge(absl::StrCat("the request has more header lines than this server's "
                                 "limit of ",
                                 limits_->max_header_lines)),
           out);
    return true;
  }
  int http_status = 400;
  const absl::Status s =
      head_lines_ == 1 ? ParseRequestLine(line, &http_status) : ParseHeader(line, true);
  if (!s.ok()) Refuse(http_status, s, out);
  return true;
}

absl::Status RequestFraming::ParseRequestLine(const std::string& line, int* http_status) {
  const size_t sp1 = line.find(' ');
  const size_t sp2 = sp1 == std::string::npos ? sp1 : line.find(' ', sp1 + 1);
  if (sp1 != std::string::npos && sp2 == std::string::npos && line[sp1 + 1] == '/') {
    *http_status = 505;
    return absl::UnimplementedError(
        "the request line has no HTTP version (HTTP/0.9): this server speaks HTTP/1.1");
  }
  if (sp2 == std::string::npos || line.find(' ', sp2 + 1) != std::string::npos) {
    return Invalid(absl::StrCat("the request line ", Quote(line),
                                " is not 'METHOD TARGET HTTP/1.1' (single spaces)"));
  }
  const absl::string_view method(line.data(), sp1);
  const absl::string_view target(line.data() + sp1 + 1, sp2 - sp1 - 1);
  const absl::string_view version(line.data() + sp2 + 1, line.size() - sp2 - 1);
  if (version != "HTTP/1.1" && version != "HTTP/1.0") {
    const bool looks_like_version = version.size() == 8 && absl::StartsWith(version, "HTTP/") &&
                                    absl::ascii_isdigit(version[5]) && version[6] == '.' &&
                                    absl::ascii_isdigit(version[7]);
    if (!looks_like_version) {
      return Invalid(absl::StrCat("the HTTP version ", Quote(version), " is not HTTP/1.1"));
    }
    *http_status = 505;
    return absl::UnimplementedError(
        absl::StrCat(version, " is not supported: this server speaks HTTP/1.1 and HTTP/1.0"));
  }
  if (!IsToken(method)) {
    return Invalid(absl::StrCat("the method ", Quote(method), " is not a token"));
  }
  if (!IsServedMethod(method)) {
    *http_status = 501;
    return absl::UnimplementedError(
        absl::StrCat("the method ", Quote(method),
                     " is not implemented: this server serves GET, HEAD, "
                     "POST, PUT, PATCH, DELETE and OPTIONS"));
  }
  if (auto s = CheckTarget(target); !s.ok()) return s;
  absl::StrAppend(&head_, line, "\r\n");
  head_info_.method = std::string(method);
  head_info_.target = std::string(target);
  return absl::OkStatus();
}

absl::Status RequestFraming::ParseHeader(const std::string& line, bool record) {
  if (line[0] == ' ' || line[0] == '\t') {
    return Invalid("a header line is folded onto the previous one (obsolete, RFC 7230 3.2.4)");
  }
  const size_t colon = line.find(':');
  if (colon == std::string::npos) {
    return Invalid(absl::StrCat("the header line ", Quote(line), " has no colon"));
  }
  const absl::string_view name(line.data(), colon);
  if (!IsToken(name)) {
    return Invalid(absl::StrCat("the header name ", Quote(name),
                                " is not a token (no spaces before the colon)"));
  }
  const absl::string_view value = TrimSpaces(absl::string_view(line).substr(colon + 1));
  if (!IsFieldValue(value)) {
    return Invalid(absl::StrCat("the header ", Quote(name), " has a control byte in its value"));
  }
  if (!record) return absl::OkStatus();
  // Passed on as "name: value", so that evhttp reads the value this parser judged.
  absl::StrAppend(&head_, name, ": ", value, "\r\n");
  Head& h = head_info_;
  if (absl::EqualsIgnoreCase(name, "Content-Length")) {
    const std::optional<uint64_t> length = ParseLength(value);
    if (!length.has_value()) {
      return Invalid(absl::StrCat("Content-Length ", Quote(value), " is not a number of bytes"));
    }
    if (h.content_length.has_value() && *h.content_length != *length) {
      return Invalid("conflicting Content-Length headers");
    }
    h.content_length = length;
  } else if (absl::EqualsIgnoreCase(name, "Transfer-Encoding")) {
    ++h.transfer_encodings;
    h.transfer_encoding = std::string(value);
  } else if (absl::EqualsIgnoreCase(name, "Expect")) {
    if (!absl::EqualsIgnoreCase(value, "100-continue")) h.expect = std::string(value);
  }
  return absl::OkStatus();
}

void RequestFraming::FinishHead(evbuffer* out) {
  const Head& h = head_info_;
  const bool chunked = h.transfer_encodings > 0;
  if (chunked && h.content_length.has_value()) {
    // RFC 7230 3.3.3: the framing is ambiguous (a classic of request smuggling).
    return Refuse(400, Invalid("both Content-Length and Transfer-Encoding"), out);
  }
  if (chunked &&
      (h.transfer_encodings > 1 || !absl::EqualsIgnoreCase(h.transfer_encoding, "chunked"))) {
    return Refuse(501,
                  absl::UnimplementedError(
                      absl::StrCat("the transfer coding ", Quote(h.transfer_encoding),
                                   " is not supported: send chunked or a Content-Length")),
                  out);
  }
  if (!h.expect.empty()) {
    return Refuse(
        417,
        absl::FailedPreconditionError(absl::StrCat("the expectation ", Quote(h.expect),
                                                   " is not supported (only 100-continue is)")),
        out);
  }
  const uint64_t length = h.content_length.value_or(0);
  if (!MethodMayHaveBody(h.method) && (chunked || length > 0)) {
    return Refuse(400, Invalid(absl::StrCat("a ", h.method, " request carries no body")), out);
  }
  body_limit_ = limits_->body_limit ? limits_->body_limit(h.method, h.target)
                                    : std::numeric_limits<uint64_t>::max();
  if (length > body_limit_) {
    return Refuse(
        413,
        TooLarge(absl::StrCat("the body of ", length, " bytes is larger than the ", body_limit_,
                              " bytes this server takes for ", h.method, " ", Quote(h.target))),
        out);
  }
  evbuffer_add(out, head_.data(), head_.size());
  // evhttp refuses a body-less POST without a length when it has a Connection header.
  if (MethodMayHaveBody(h.method) && !chunked && !h.content_length.has_value()) {
    evbuffer_add_printf(out, "Content-Length: 0\r\n");
  }
  evbuffer_add(out, "\r\n", 2);
  ++requests_;
  remaining_ = length;
  body_bytes_ = 0;
  head_bytes_ = 0;
  head_lines_ = 0;
  state_ = chunked ? State::kChunkSize : length > 0 ? State::kBody : State::kHead;
  if (state_ == State::kHead) FinishRequest();
}

bool RequestFraming::PassBody(evbuffer* out) {
  const size_t n =
      static_cast<size_t>(std::min<uint64_t>(remaining_, evbuffer_get_length(pending_)));
  evbuffer_remove_buffer(pending_, out, n);
  remaining_ -= n;
  if (remaining_ == 0) {
    if (state_ == State::kBody) {
      FinishRequest();
    } else {
      state_ = State::kChunkEnd;
    }
  }
  return true;
}

bool RequestFraming::StepChunkSize(evbuffer* out) {
  std::string line;
  size_t raw_size = 0;
  switch (TakeLine(kMaxChunkLineBytes, &line, &raw_size)) {
    case Line::kPartial:
      return false;
    case Line::kTooLong:
      Refuse(400, Invalid("a chunk-size line is longer than 4096 bytes"), out);
      return true;
    case Line::kComplete:
      break;
  }
  size_t digits = 0;
  uint64_t size = 0;
  while (digits < line.size() && absl::ascii_isxdigit(static_cast<unsigned char>(line[digits]))) {
    const char c = line[digits++];
    const uint64_t v = absl::ascii_isdigit(c) ? c - '0' : absl::ascii_tolower(c) - 'a' + 10;
    size = size > (std::numeric_limits<uint64_t>::max() >> 4) ? std::numeric_limits<uint64_t>::max()
                                                              : size << 4 | v;
  }
  const absl::string_view rest = absl::string_view(line).substr(digits);
  // After the size: nothing, or chunk extensions (";name=value", ignored) after optional spaces.
  const bool extension_ok = rest.empty() || rest[0] == ';' || rest[0] == ' ' || rest[0] == '\t';
  if (digits == 0 || !extension_ok || !IsFieldValue(rest)) {
    Refuse(400, Invalid(absl::StrCat("the chunk size ", Quote(line), " is not hexadecimal")), out);
    return true;
  }
  if (size > body_limit_ - body_bytes_) {
    Refuse(413,
           TooLarge(absl::StrCat("a chunk of ", line.substr(0, digits),
                                 " (hexadecimal) bytes takes the body past the ", body_limit_,
                                 " bytes this server takes for ", head_info_.method, " ",
                                 Quote(head_info_.target))),
           out);
    return true;
  }
  if (size == 0) {
    state_ = State::kTrailers;  // the last chunk goes on with the end of the trailers
    return true;
  }
  evbuffer_add_printf(out, "%" PRIx64 "\r\n", size);
  body_bytes_ += size;
  remaining_ = size;
  state_ = State::kChunkData;
  return true;
}

bool RequestFraming::StepChunkEnd(evbuffer* out) {
  char end[2];
  const ev_ssize_t n = evbuffer_copyout(pending_, end, 2);
  if (n >= 1 && end[0] == '\n') {
    evbuffer_drain(pending_, 1);
  } else if (n == 1 && end[0] == '\r') {
    return false;
  } else if (n == 2 && end[0] == '\r' && end[1] == '\n') {
    evbuffer_drain(pending_, 2);
  } else {
    Refuse(400,
           Invalid("a chunk's data is not followed by CRLF (a chunk size that does not "
                   "match its data)"),
           out);
    return true;
  }
  evbuffer_add(out, "\r\n", 2);
  state_ = State::kChunkSize;
  return true;
}

bool RequestFraming::StepTrailer(evbuffer* out) {
  std::string line;
  size_t raw_size = 0;
  switch (TakeLine(limits_->max_header_bytes - head_bytes_, &line, &raw_size)) {
    case Line::kPartial:
      return false;
    case Line::kTooLong:
      Refuse(431,
             TooLarge(absl::StrCat("the chunked body's trailers are longer than this "
                                   "server's limit of ",
                                   limits_->max_header_bytes, " bytes")),
             out);
      return true;
    case Line::kComplete:
      break;
  }
  head_bytes_ += raw_size;
  if (line.empty()) {
    evbuffer_add(out, "0\r\n\r\n", 5);
    FinishRequest();
    return true;
  }
  if (++head_lines_ > limits_->max_header_lines) {
    Refuse(431,
           TooLarge(absl::StrCat("the chunked body has more trailer lines than this "
                                 "server's limit of ",
                                 limits_->max_header_lines)),
           out);
    return true;
  }
  if (auto s = ParseHeader(line, false); !s.ok()) Refuse(400, s, out);
  return true;
}

void RequestFraming::FinishRequest() {
  state_ = State::kHead;
  head_.clear();
  head_bytes_ = 0;
  head_lines_ = 0;
  head_info_ = Head();
}

void RequestFraming::Refuse(int http_status, absl::Status status, evbuffer* out) {
  const bool in_chunked_body =
      state_ == State::kChunkSize || state_ == State::kChunkEnd || state_ == State::kTrailers;
  if (in_chunked_body) {
    // evhttp has this request's head and whole chunks: end its body (a line end it skips, the
    // last chunk, no trailers), and the request itself is answered with the refusal.
    evbuffer_add(out, "\r\n0\r\n\r\n", 7);
  } else {
    // Nothing of this request was passed on: a stand-in takes its place.
    evbuffer_add(out, "GET / HTTP/1.1\r\n\r\n", 18);
    ++requests_;
  }
  refusal_ = FramingRefusal{http_status, std::move(status), requests_ - 1};
  state_ = State::kRefused;
}

}  // namespace tif::server
