#include "server/http_error.h"

#include <string>

#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "proto/rpc_status.h"
#include "server/status_convert.h"

namespace tif::server {

namespace pb = google::protobuf;

HttpResponse ErrorResponse(const absl::Status& status) {
  return ErrorResponse(status, ToHttpStatus(status.code()));
}

HttpResponse ErrorResponse(const absl::Status& status, int http_status) {
  HttpResponse res;
  res.status = http_status;
  // The google.rpc.Status in the protobuf JSON mapping (details with their "@type"), the code
  // by name as in v1's first release, and "details" always present so that clients need not
  // test for it.
  std::string json;
  (void)pb::util::MessageToJsonString(rpc::ToRpcStatus(status), &json);
  pb::Struct error;
  (void)pb::util::JsonStringToMessage(json, &error);
  (*error.mutable_fields())["code"].set_string_value(absl::StatusCodeToString(status.code()));
  (*error.mutable_fields())["message"].set_string_value(rpc::ValidUtf8(status.message()));
  if (error.fields().count("details") == 0) {
    (void)(*error.mutable_fields())["details"].mutable_list_value();
  }
  (void)pb::util::MessageToJsonString(error, &res.body);
  return res;
}

}  // namespace tif::server
