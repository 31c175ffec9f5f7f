// The one way a stored type declares its format.
//
// A type lists its fields once, in order, in a function template that both directions run:
//
//   template <typename Fields, typename Self>  // Self: T when reading, const T when writing
//   void T::StoredFields(Fields& f, Self& self) {
//     f.Field("threshold", self.threshold_);
//     if (f.version() >= 2) f.Field("aided scales", self.aided_scale_);
//     f.Part("schema", self.schema_);
//   }
//
// FieldWriter appends each field to a ByteWriter; FieldReader reads each into the same member.
// The reader remembers the first failure and skips every later field, so a format is stated
// without a check after each read; the caller asks status() once, then validates the values
// (ranges, shapes) before it trusts them. Writing and reading cannot drift apart: there is one
// list. Fields that did not exist in an older version are read only from files that have them,
// so the member keeps the default the caller set for those files.
//
// Whole files are sealed (SealedFormat): magic, u32 format version, the fields, and a 64-bit
// FNV-1a checksum of everything before it. Parts stored inside others (a schema, a scaler, a
// network) have no envelope; one with versions of its own stores them with Version().
//
// Encoding (little-endian, models/byte_io.h): u32 for bool (0 or 1), enums and int; u64 for
// int64_t and lengths; f64 for doubles; strings, vectors and matrices length-prefixed.
#ifndef TIF_MODELS_STORED_FORMAT_H_
#define TIF_MODELS_STORED_FORMAT_H_

#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "models/byte_io.h"

namespace tif {

// A sealed file's envelope: what it starts with and which versions this build reads.
struct SealedFormat {
  const char* magic;  // e.g. "TIFFLT"
  const char* what;   // names the file in errors: "filter model"
  uint32_t version;   // what this build writes
  uint32_t oldest;    // the oldest version this build still reads
};

class FieldWriter {
 public:
  explicit FieldWriter(ByteWriter& out, uint32_t version = 0) : out_(out), version_(version) {}

  static constexpr bool kReading = false;
  // The version being written (0 for a part without versions of its own).
  uint32_t version() const { return version_; }

  void Field(const char*, uint32_t v) { out_.U32(v); }
  void Field(const char*, uint64_t v) { out_.U64(v); }
  void Field(const char*, int v) { out_.U32(static_cast<uint32_t>(v)); }
  void Field(const char*, int64_t v) { out_.U64(static_cast<uint64_t>(v)); }
  void Field(const char*, double v) { out_.F64(v); }
  void Field(const char*, bool v) { out_.U32(v ? 1 : 0); }
  void Field(const char*, const std::string& v) { out_.Bytes(v); }
  void Field(const char*, const Eigen::VectorXd& v) { out_.Vector(v); }
  void Field(const char*, const Eigen::MatrixXd& v) { out_.Matrix(v); }
  void Field(const char*, const std::vector<double>& v) {
    out_.Vector(Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size())));
  }
  template <typename E, typename = std::enable_if_t<std::is_enum_v<E>>>
  void Field(const char*, E v, E /*last*/) {
    out_.U32(static_cast<uint32_t>(v));
  }
  // An int stored as v + shift (so that -1, "none", is stored as 0 with shift 1).
  void ShiftedInt(const char*, int v, int shift) { out_.U32(static_cast<uint32_t>(v + shift)); }

  // A part with a Serialize(ByteWriter&) of its own (held by value or by pointer).
  template <typename T>
  void Part(const char*, const T& part) {
    Deref(part).Serialize(out_);
  }
  template <typename T, typename Load>
  void Part(const char* name, const T& part, Load&&) {
    Part(name, part);
  }

  // A u32 count, then each element's fields (`fields(element)`); `max` bounds the reader.
  template <typename T, typename Fn>
  void Sequence(const char*, const std::vector<T>& v, size_t, Fn&& fields) {
    out_.U32(static_cast<uint32_t>(v.size()));
    for (const T& e : v) fields(e);
  }
  // The same with a u64 count.
  template <typename T, typename Fn>
  void LongSequence(const char*, const std::vector<T>& v, size_t, Fn&& fields) {
    out_.U64(static_cast<uint64_t>(v.size()));
    for (const T& e : v) fields(e);
  }
  // More fields of each element of a sequence stored earlier (no count of its own).
  template <typename T, typename Fn>
  void ForEach(const std::vector<T>& v, Fn&& fields) {
    for (const T& e : v) fields(e);
  }
  // A u32 count of what follows, for elements the caller stores itself; `max` bounds the reader.
  void Count(const char*, size_t n, size_t) { out_.U32(static_cast<uint32_t>(n)); }

  // A part's own format version: written as `current`.
  void Version(const char*, uint32_t current, uint32_t) {
    out_.U32(current);
    version_ = current;
  }

  // Always OK: writing cannot fail.
  bool ok() const { return true; }
  absl::Status status() const { return absl::OkStatus(); }

 private:
  template <typename T>
  static const T& Deref(const T& v) {
    return v;
  }
  template <typename T>
  static const T& Deref(const std::shared_ptr<T>& p) {
    return *p;
  }
  template <typename T>
  static const T& Deref(const std::unique_ptr<T>& p) {
    return *p;
  }
  template <typename T>
  static const T& Deref(const std::optional<T>& p) {
    return *p;
  }

  ByteWriter& out_;
  uint32_t version_;
};

class FieldReader {
 public:
  explicit FieldReader(ByteReader& in, uint32_t version = 0) : in_(in), version_(version) {}

  static constexpr bool kReading = true;
  // The version being read: fields added later than it are absent.
  uint32_t version() const { return version_; }

  void Field(const char* name, uint32_t& v) { Read(name, v, &ByteReader::U32); }
  void Field(const char* name, uint64_t& v) { Read(name, v, &ByteReader::U64); }
  void Field(const char* name, double& v) { Read(name, v, &ByteReader::F64); }
  void Field(const char* name, std::string& v) { Read(name, v, &ByteReader::Bytes); }
  void Field(const char* name, Eigen::VectorXd& v) { Read(name, v, &ByteReader::Vector); }
  void Field(const char* name, Eigen::MatrixXd& v) { Read(name, v, &ByteReader::Matrix); }
  void Field(const char* name, int& v);      // refuses a u32 above INT32_MAX
  void Field(const char* name, int64_t& v);  // refuses a u64 above INT64_MAX
  void Field(const char* name, bool& v);     // refuses anything but 0 and 1
  void Field(const char* name, std::vector<double>& v);
  // An enum: refuses codes above `last` (its largest enumerator).
  template <typename E, typename = std::enable_if_t<std::is_enum_v<E>>>
  void Field(const char* name, E& v, E last) {
    uint32_t code = 0;
    Field(name, code);
    if (!ok()) return;
    if (code > static_cast<uint32_t>(last)) {
      Fail(name,
           absl::StrCat("code ", code, " is unknown, expected 0 to ", static_cast<uint32_t>(last)));
      return;
    }
    v = static_cast<E>(code);
  }
  void ShiftedInt(const char* name, int& v, int shift);

  // A part read by T::Deserialize(ByteReader&), or by `load(ByteReader&)` returning StatusOr.
  template <typename T>
  void Part(const char* name, T& part) {
    Part(name, part, [](ByteReader& r) { return Loader<T>::Load(r); });
  }
  template <typename T, typename Load>
  void Part(const char*, T& part, Load&& load) {
    if (!ok()) return;
    auto loaded = load(in_);
    if (!loaded.ok()) {
      status_ = loaded.status();
      return;
    }
    part = *std::move(loaded);
  }

  template <typename T, typename Fn>
  void Sequence(const char* name, std::vector<T>& v, size_t max, Fn&& fields) {
    uint32_t n = 0;
    Field(name, n);
    ReadElements(name, v, n, max, fields);
  }
  template <typename T, typename Fn>
  void LongSequence(const char* name, std::vector<T>& v, size_t max, Fn&& fields) {
    uint64_t n = 0;
    Field(name, n);
    ReadElements(name, v, n, max, fields);
  }
  template <typename T, typename Fn>
  void ForEach(std::vector<T>& v, Fn&& fields) {
    for (T& e : v) {
      if (!ok()) return;
      fields(e);
    }
  }

  void Count(const char* name, size_t& n, size_t max) {
    uint32_t stored = 0;
    Field(name, stored);
    if (!ok()) return;
    if (stored > max || stored > in_.remaining()) {
      Fail(name, absl::StrCat("count ", stored, " is implausible, expected at most ", max));
      return;
    }
    n = stored;
  }

  // Reads a part's own format version; FAILED_PRECONDITION outside [oldest, current].
  void Version(const char* what, uint32_t current, uint32_t oldest);

  bool ok() const { return status_.ok(); }
  // The first failure, naming the field; OK when every field was read.
  const absl::Status& status() const { return status_; }
  // Marks the read as failed (a value out of range): DATA_LOSS at the current byte.
  void Fail(const char* name, absl::string_view detail);

  ByteReader& bytes() { return in_; }

 private:
  template <typename T>
  struct Loader {
    static auto Load(ByteReader& r) { return T::Deserialize(r); }
  };
  template <typename T>
  struct Loader<std::shared_ptr<const T>> {
    static auto Load(ByteReader& r) { return T::Deserialize(r); }
  };
  template <typename T>
  struct Loader<std::optional<T>> {
    static auto Load(ByteReader& r) { return T::Deserialize(r); }
  };

  template <typename T, typename R>
  void Read(const char* name, T& v, absl::StatusOr<R> (ByteReader::*read)()) {
    if (!ok()) return;
    auto x = (in_.*read)();
    if (!x.ok()) {
      status_ = Annotate(x.status(), name);
      return;
    }
    v = *std::move(x);
  }
  template <typename T, typename Fn>
  void ReadElements(const char* name, std::vector<T>& v, uint64_t n, size_t max, Fn& fields) {
    if (!ok()) return;
    // Every element takes at least a byte: a count beyond what is left is corrupt, whatever `max`.
    if (n > max || n > in_.remaining()) {
      Fail(name, absl::StrCat("count ", n, " is implausible, expected at most ", max));
      return;
    }
    v.clear();
    v.resize(static_cast<size_t>(n));
    for (T& e : v) {
      if (!ok()) return;
      fields(e);
    }
  }
  static absl::Status Annotate(const absl::Status& s, const char* name);

  ByteReader& in_;
  uint32_t version_;
  absl::Status status_;
};

// Writes magic | u32 format.version | `fields(FieldWriter&)` | checksum.
template <typename Fn>
std::string Seal(const SealedFormat& format, Fn&& fields) {
  ByteWriter w;
  FieldWriter f(w);
  f.Version(format.what, format.version, format.oldest);
  fields(f);
  return SealWithChecksum(std::string(format.magic) + w.data());
}

namespace stored_format_internal {
// Checks the checksum and the magic, reads the version and refuses one outside the format's.
absl::StatusOr<uint32_t> OpenEnvelope(const SealedFormat& format, ByteReader& r);
}  // namespace stored_format_internal

// Opens what Seal wrote and reads its fields with `fields(FieldReader&)` (f.version() is the
// file's). DATA_LOSS for a bad checksum, truncation or trailing bytes; INVALID_ARGUMENT for
// another magic; FAILED_PRECONDITION for a version this build does not read. Every byte must
// be used. `fields` may itself return a status (its validation), which is passed on.
template <typename Fn>
absl::Status Unseal(const SealedFormat& format, absl::string_view bytes, Fn&& fields) {
  auto body = OpenSealed(bytes, format.what);
  if (!body.ok()) return body.status();
  ByteReader r(*body, format.what);
  auto version = stored_format_internal::OpenEnvelope(format, r);
  if (!version.ok()) return version.status();
  FieldReader f(r, *version);
  if constexpr (std::is_same_v<std::invoke_result_t<Fn, FieldReader&>, void>) {
    fields(f);
    if (!f.ok()) return f.status();
  } else {
    absl::Status s = fields(f);
    if (!f.ok()) return f.status();
    if (!s.ok()) return s;
  }
  return r.ExpectEnd();
}

}  // namespace tif

#endif  // TIF_MODELS_STORED_FORMAT_H_
