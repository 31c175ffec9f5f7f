// The API's JSON error body, the one conversion point from absl::Status to an HTTP error answer
// (docs/design.md, "Conventions": errors). The REST adapter and the metrics port answer their own
// errors with it, and the HTTP layer (server/http_server.h) answers with it the requests it
// refuses before a handler sees them (malformed framing, oversized heads and bodies, unsupported
// methods), so that every HTTP error the server sends, on any port, has the same shape:
//   {"code": "INVALID_ARGUMENT", "message": "...", "details": [...]}
// with `details` the google.rpc details in the protobuf JSON mapping (each with its "@type").
#ifndef TIF_SERVER_HTTP_ERROR_H_
#define TIF_SERVER_HTTP_ERROR_H_

#include "absl/status/status.h"
#include "server/http_server.h"

namespace tif::server {

// REQUIRES: !status.ok(). The HTTP status is google.rpc's mapping of the code
// (server/status_convert.h).
HttpResponse ErrorResponse(const absl::Status& status);

// The same body with an HTTP status the canonical codes cannot express (413, 414, 415, 417,
// 431, 505).
HttpResponse ErrorResponse(const absl::Status& status, int http_status);

}  // namespace tif::server

#endif  // TIF_SERVER_HTTP_ERROR_H_
