#include "models/message_schema.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace tif {

absl::Status ValidateSchema(const MessageSchema& s) {
  if (s.message_size < 1 || s.message_size > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("schema.message_size is ", s.message_size, ", expected 1..4096"));
  }
  if (s.spatial_dims != 2 && s.spatial_dims != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("schema.spatial_dims is ", s.spatial_dims, ", expected 2 or 3"));
  }
  auto check_block = [&](int offset, const char* name) -> absl::Status {
    if (offset < -1 || offset + s.spatial_dims > s.message_size) {
      return absl::InvalidArgumentError(absl::StrCat(
          "schema.", name, " is ", offset, ": a ", s.spatial_dims,
          "D block must fit in a message of ", s.message_size, " values (or -1 for none)"));
    }
    return absl::OkStatus();
  };
  if (auto st = check_block(s.position_offset, "position_offset"); !st.ok()) return st;
  if (auto st = check_block(s.velocity_offset, "velocity_offset"); !st.ok()) return st;
  if (s.has_position() && s.has_velocity() &&
      std::abs(s.position_offset - s.velocity_offset) < s.spatial_dims) {
    return absl::InvalidArgumentError(absl::StrCat("schema position block at ", s.position_offset,
                                                   " overlaps velocity block at ",
                                                   s.velocity_offset));
  }
  if (!(s.dt > 0) || !std::isfinite(s.dt)) {
    return absl::InvalidArgumentError(absl::StrCat("schema.dt is ", s.dt, ", expected > 0"));
  }
  return absl::OkStatus();
}

absl::Status ValidateMessage(const MessageSchema& schema, const Eigen::VectorXd& message,
                             const std::string& what) {
  if (message.size() != schema.message_size) {
    return absl::InvalidArgumentError(absl::StrCat(what, " has ", message.size(),
                                                   " values, schema expects ",
                                                   schema.message_size));
  }
  for (Eigen::Index i = 0; i < message.size(); ++i) {
    if (!std::isfinite(message(i))) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " value ", i, " is ", message(i), ", expected a finite number"));
    }
  }
  return absl::OkStatus();
}

void MessageSchema::Serialize(ByteWriter& w) const {
  w.U32(static_cast<uint32_t>(message_size));
  w.U32(static_cast<uint32_t>(spatial_dims));
  w.U32(static_cast<uint32_t>(position_offset + 1));
  w.U32(static_cast<uint32_t>(velocity_offset + 1));
  w.F64(dt);
}

absl::StatusOr<MessageSchema> MessageSchema::Deserialize(ByteReader& r) {
  MessageSchema s;
  auto size = r.U32();
  if (!size.ok()) return size.status();
  auto dims = r.U32();
  if (!dims.ok()) return dims.status();
  auto pos = r.U32();
  if (!pos.ok()) return pos.status();
  auto vel = r.U32();
  if (!vel.ok()) return vel.status();
  auto dt = r.F64();
  if (!dt.ok()) return dt.status();
  s.message_size = static_cast<int>(*size);
  s.spatial_dims = static_cast<int>(*dims);
  s.position_offset = static_cast<int>(*pos) - 1;
  s.velocity_offset = static_cast<int>(*vel) - 1;
  s.dt = *dt;
  if (auto st = ValidateSchema(s); !st.ok()) return r.Error(st.message());
  return s;
}

}  // namespace tif
