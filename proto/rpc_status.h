// google.rpc error details on absl::Status: the core attaches them where an error arises (as
// payloads keyed by the detail's type URL), and each transport's one conversion point sends
// them: gRPC in grpc-status-details-bin (a serialized google.rpc.Status), REST under "details"
// of the error body (the same messages in the protobuf JSON mapping).
#ifndef TIF_PROTO_RPC_STATUS_H_
#define TIF_PROTO_RPC_STATUS_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"
#include "google/rpc/status.pb.h"

namespace tif::rpc {

// The resource type in ResourceInfo details.
inline constexpr char kDetectorType[] = "tif.v1.Detector";

// INVALID_ARGUMENT with a BadRequest naming `field` (a request field path: "spec.kind",
// "frames[2].agent", "page_token").
absl::Status InvalidField(absl::string_view field, absl::string_view message);

// `status` with one more detail; an OK status stays OK. Field violations accumulate in one
// BadRequest; the other details replace an earlier one of their type.
absl::Status WithFieldViolation(absl::Status status, absl::string_view field,
                                absl::string_view description);
absl::Status WithResourceInfo(absl::Status status, absl::string_view resource_name);
absl::Status WithRetryInfo(absl::Status status, absl::Duration retry_delay);
absl::Status WithQuotaFailure(absl::Status status, absl::string_view subject);

// `text` with every byte that is not part of valid UTF-8 replaced by '?'.
std::string ValidUtf8(absl::string_view text);

// The google.rpc.Status of `status`: its code, its message (as valid UTF-8: a message may quote
// request bytes) and every google.rpc detail.
google::rpc::Status ToRpcStatus(const absl::Status& status);

// Prefixes the message with "`context`: ", keeping every detail.
absl::Status WithContext(const absl::Status& status, absl::string_view context);

}  // namespace tif::rpc

#endif  // TIF_PROTO_RPC_STATUS_H_
