#include "models/stored_format.h"

#include <limits>

#include "absl/strings/str_cat.h"

namespace tif {

absl::Status FieldReader::Annotate(const absl::Status& s, const char* name) {
  return absl::Status(s.code(), absl::StrCat(s.message(), " (reading ", name, ")"));
}

void FieldReader::Fail(const char* name, absl::string_view detail) {
  if (!ok()) return;
  status_ = in_.Error(absl::StrCat(name, ": ", detail));
}

void FieldReader::Field(const char* name, int& v) {
  uint32_t x = 0;
  Field(name, x);
  if (!ok()) return;
  if (x > static_cast<uint32_t>(std::numeric_limits<int>::max())) {
    Fail(name, absl::StrCat("value ", x, " is out of range, expected at most ",
                            std::numeric_limits<int>::max()));
    return;
  }
  v = static_cast<int>(x);
}

void FieldReader::Field(const char* name, int64_t& v) {
  uint64_t x = 0;
  Field(name, x);
  if (!ok()) return;
  if (x > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
    Fail(name, absl::StrCat("value ", x, " is out of range, expected at most ",
                            std::numeric_limits<int64_t>::max()));
    return;
  }
  v = static_cast<int64_t>(x);
}

void FieldReader::Field(const char* name, bool& v) {
  uint32_t x = 0;
  Field(name, x);
  if (!ok()) return;
  if (x > 1) {
    Fail(name, absl::StrCat("flag is ", x, ", expected 0 or 1"));
    return;
  }
  v = x == 1;
}

void FieldReader::Field(const char* name, std::vector<double>& v) {
  Eigen::VectorXd x;
  Field(name, x);
  if (!ok()) return;
  v.assign(x.data(), x.data() + x.size());
}

void FieldReader::ShiftedInt(const char* name, int& v, int shift) {
  uint32_t x = 0;
  Field(name, x);
  if (!ok()) return;
  const int64_t value = static_cast<int64_t>(x) - shift;
  if (value < std::numeric_limits<int>::min() || value > std::numeric_limits<int>::max()) {
    Fail(name, absl::StrCat("stored value ", x, " is out of range"));
    return;
  }
  v = static_cast<int>(value);
}

void FieldReader::Version(const char* what, uint32_t current, uint32_t oldest) {
  uint32_t v = 0;
  Field(what, v);
  if (!ok()) return;
  if (v < oldest || v > current) {
    status_ = absl::FailedPreconditionError(absl::StrCat(
        what, " has format version ", v, ", this build reads ", oldest, " to ", current));
    return;
  }
  version_ = v;
}

namespace stored_format_internal {

absl::StatusOr<uint32_t> OpenEnvelope(const SealedFormat& format, ByteReader& r) {
  if (auto s = r.ExpectMagic(format.magic); !s.ok()) return s;
  FieldReader f(r);
  f.Version(format.what, format.version, format.oldest);
  if (!f.ok()) return f.status();
  return f.version();
}

}  // namespace stored_format_internal
}  // namespace tif
