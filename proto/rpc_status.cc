#include "proto/rpc_status.h"

#include <optional>

#include "absl/strings/cord.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/duration.pb.h"
#include "google/rpc/error_details.pb.h"

namespace tif::rpc {
namespace {

constexpr absl::string_view kTypePrefix = "type.googleapis.com/";

std::string TypeUrl(const google::protobuf::Message& m) {
  return absl::StrCat(kTypePrefix, m.GetDescriptor()->full_name());
}

template <typename Detail>
std::optional<Detail> Payload(const absl::Status& status) {
  Detail detail;
  auto bytes = status.GetPayload(TypeUrl(detail));
  if (!bytes.has_value() || !detail.ParseFromString(std::string(*bytes))) return std::nullopt;
  return detail;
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
absl::Status Attach(absl::Status status, const google::protobuf::Message& detail) {
  if (!status.ok()) status.SetPayload(TypeUrl(detail), absl::Cord(detail.SerializeAsString()));
  return status;
}

}  // namespace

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

absl::Status InvalidField(absl::string_view field, absl::string_view message) {
  return WithFieldViolation(absl::InvalidArgumentError(message), field, message);
}

absl::Status WithFieldViolation(absl::Status status, absl::string_view field,
                                absl::string_view description) {
  google::rpc::BadRequest bad = Payload<google::rpc::BadRequest>(status).value_or(
      google::rpc::BadRequest());
  auto* v = bad.add_field_violations();
  v->set_field(std::string(field));
  v->set_description(std::string(description));
  return Attach(std::move(status), bad);
}

absl::Status WithResourceInfo(absl::Status status, absl::string_view resource_name) {
  google::rpc::ResourceInfo info;
  info.set_resource_type(kDetectorType);
  info.set_resource_name(std::string(resource_name));
  info.set_description(std::string(status.message()));
  return Attach(std::move(status), info);
}

absl::Status WithRetryInfo(absl::Status status, absl::Duration retry_delay) {
  google::rpc::RetryInfo retry;
  const int64_t ms = absl::ToInt64Milliseconds(retry_delay);
  retry.mutable_retry_delay()->set_seconds(ms / 1000);
  retry.mutable_retry_delay()->set_nanos(static_cast<int32_t>(ms % 1000) * 1'000'000);
  return Attach(std::move(status), retry);
}

absl::Status WithQuotaFailure(absl::Status status, absl::string_view subject) {
  google::rpc::QuotaFailure quota;
  auto* v = quota.add_violations();
  v->set_subject(std::string(subject));
  v->set_description(std::string(status.message()));
  return Attach(std::move(status), quota);
}

google::rpc::Status ToRpcStatus(const absl::Status& status) {
  google::rpc::Status out;
  out.set_code(static_cast<int>(status.code()));
  out.set_message(ValidUtf8(status.message()));
  status.ForEachPayload([&](absl::string_view type_url, const absl::Cord& bytes) {
    if (!absl::StartsWith(type_url, kTypePrefix)) return;
    auto* any = out.add_details();
    any->set_type_url(std::string(type_url));
    any->set_value(std::string(bytes));
  });
  return out;
}

absl::Status WithContext(const absl::Status& status, absl::string_view context) {
  if (status.ok()) return status;
  absl::Status out(status.code(), absl::StrCat(context, ": ", status.message()));
  status.ForEachPayload([&](absl::string_view type_url, const absl::Cord& bytes) {
    out.SetPayload(type_url, bytes);
  });
  return out;
}

}  // namespace tif::rpc
