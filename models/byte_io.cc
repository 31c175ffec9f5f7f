#include "models/byte_io.h"

#include <cstring>

#include "absl/strings/str_cat.h"

namespace tif {
namespace {

// Upper bound on any decoded element count: a guard against corrupt sizes, far above real models
// (a 60,000 x 48 baseline is 2.9M values).
constexpr uint64_t kMaxElements = uint64_t{1} << 28;

template <typename T>
void AppendRaw(std::string& out, T v) {
  char buf[sizeof(T)];
  std::memcpy(buf, &v, sizeof(T));
  out.append(buf, sizeof(T));
}

}  // namespace

void ByteWriter::U32(uint32_t v) { AppendRaw(data_, v); }
void ByteWriter::U64(uint64_t v) { AppendRaw(data_, v); }
void ByteWriter::F64(double v) { AppendRaw(data_, v); }

void ByteWriter::Bytes(absl::string_view s) {
  U64(s.size());
  data_.append(s.data(), s.size());
}

void ByteWriter::Vector(const Eigen::VectorXd& v) {
  U64(static_cast<uint64_t>(v.size()));
  data_.append(reinterpret_cast<const char*>(v.data()), sizeof(double) * v.size());
}

void ByteWriter::Matrix(const Eigen::MatrixXd& m) {
  U64(static_cast<uint64_t>(m.rows()));
  U64(static_cast<uint64_t>(m.cols()));
  data_.append(reinterpret_cast<const char*>(m.data()), sizeof(double) * m.size());
}

absl::Status ByteReader::Error(absl::string_view detail) const {
  return absl::DataLossError(absl::StrCat(what_, " is corrupt at byte ", pos_, ": ", detail));
}

absl::Status ByteReader::Need(size_t n) const {
  if (remaining() < n) {
    return absl::DataLossError(absl::StrCat(what_, " is truncated: needed ", n, " more bytes at byte ",
                                            pos_, ", only ", remaining(), " left"));
  }
  return absl::OkStatus();
}

absl::StatusOr<uint32_t> ByteReader::U32() {
  if (auto s = Need(4); !s.ok()) return s;
  uint32_t v;
  std::memcpy(&v, data_.data() + pos_, 4);
  pos_ += 4;
  return v;
}

absl::StatusOr<uint64_t> ByteReader::U64() {
  if (auto s = Need(8); !s.ok()) return s;
  uint64_t v;
  std::memcpy(&v, data_.data() + pos_, 8);
  pos_ += 8;
  return v;
}

absl::StatusOr<double> ByteReader::F64() {
  if (auto s = Need(8); !s.ok()) return s;
  double v;
  std::memcpy(&v, data_.data() + pos_, 8);
  pos_ += 8;
  return v;
}

absl::StatusOr<std::string> ByteReader::Bytes() {
  auto n = U64();
  if (!n.ok()) return n.status();
  if (*n > kMaxElements) return Error(absl::StrCat("string length ", *n, " is implausible"));
  if (auto s = Need(*n); !s.ok()) return s;
  std::string out(data_.substr(pos_, *n));
  pos_ += *n;
  return out;
}

absl::StatusOr<Eigen::VectorXd> ByteReader::Vector() {
  auto n = U64();
  if (!n.ok()) return n.status();
  if (*n > kMaxElements) return Error(absl::StrCat("vector length ", *n, " is implausible"));
  if (auto s = Need(*n * sizeof(double)); !s.ok()) return s;
  Eigen::VectorXd v(static_cast<Eigen::Index>(*n));
  // An empty vector has no storage: memcpy must not see its null pointer, even for 0 bytes.
  if (*n > 0) std::memcpy(v.data(), data_.data() + pos_, *n * sizeof(double));
  pos_ += *n * sizeof(double);
  return v;
}

absl::StatusOr<Eigen::MatrixXd> ByteReader::Matrix() {
  auto rows = U64();
  if (!rows.ok()) return rows.status();
  auto cols = U64();
  if (!cols.ok()) return cols.status();
  if (*rows > kMaxElements || *cols > kMaxElements || *rows * *cols > kMaxElements) {
    return Error(absl::StrCat("matrix shape ", *rows, " x ", *cols, " is implausible"));
  }
  const uint64_t n = *rows * *cols;
  if (auto s = Need(n * sizeof(double)); !s.ok()) return s;
  Eigen::MatrixXd m(static_cast<Eigen::Index>(*rows), static_cast<Eigen::Index>(*cols));
  if (n > 0) std::memcpy(m.data(), data_.data() + pos_, n * sizeof(double));
  pos_ += n * sizeof(double);
  return m;
}

absl::Status ByteReader::ExpectMagic(absl::string_view magic) {
  if (remaining() < magic.size() || data_.substr(pos_, magic.size()) != magic) {
    return absl::InvalidArgumentError(
        absl::StrCat(what_, " does not start with the expected magic '", magic, "'"));
  }
  pos_ += magic.size();
  return absl::OkStatus();
}

absl::Status ByteReader::ExpectEnd() const {
  if (remaining() != 0) {
    return Error(absl::StrCat(remaining(), " unexpected trailing bytes"));
  }
  return absl::OkStatus();
}

}  // namespace tif

namespace tif {
namespace {

uint64_t Fnv1a(absl::string_view data) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : data) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

std::string SealWithChecksum(std::string body) {
  const uint64_t h = Fnv1a(body);
  AppendRaw(body, h);
  return body;
}

absl::StatusOr<absl::string_view> OpenSealed(absl::string_view sealed, absl::string_view what) {
  if (sealed.size() < sizeof(uint64_t)) {
    return absl::DataLossError(
        absl::StrCat(what, " is truncated: ", sealed.size(), " bytes, too short for a checksum"));
  }
  const absl::string_view body = sealed.substr(0, sealed.size() - sizeof(uint64_t));
  uint64_t stored;
  std::memcpy(&stored, sealed.data() + body.size(), sizeof(uint64_t));
  if (stored != Fnv1a(body)) {
    return absl::DataLossError(
        absl::StrCat(what, " fails its checksum: the file is truncated or corrupt"));
  }
  return body;
}

}  // namespace tif
