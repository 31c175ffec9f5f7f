#include "models/message_schema.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "models/stored_format.h"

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

template <typename Fields, typename Self>
void MessageSchema::StoredFields(Fields& f, Self& self) {
  f.Field("message size", self.message_size);
  f.Field("spatial dimensions", self.spatial_dims);
  // Offsets are stored plus one, so that "none" (-1) is 0.
  f.ShiftedInt("position offset", self.position_offset, 1);
  f.ShiftedInt("velocity offset", self.velocity_offset, 1);
  f.Field("dt", self.dt);
}

void MessageSchema::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  StoredFields(f, *this);
}

absl::StatusOr<MessageSchema> MessageSchema::Deserialize(ByteReader& r) {
  MessageSchema s;
  FieldReader f(r);
  StoredFields(f, s);
  if (!f.ok()) return f.status();
  if (auto st = ValidateSchema(s); !st.ok()) return r.Error(st.message());
  return s;
}

}  // namespace tif
