// Little-endian binary encoding for fitted state (policies, scalers, detectors). Writers append to
// a string; readers consume a string_view and fail with DATA_LOSS on truncation or implausible
// sizes, so a corrupt file can never allocate gigabytes or read past its end. Stored types do not
// call these field by field: they declare their formats with models/stored_format.h, built on them.
#ifndef TIF_MODELS_BYTE_IO_H_
#define TIF_MODELS_BYTE_IO_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace tif {

class ByteWriter {
 public:
  void U32(uint32_t v);
  void U64(uint64_t v);
  void F64(double v);
  void Bytes(absl::string_view s);  // length-prefixed
  void Vector(const Eigen::VectorXd& v);
  void Matrix(const Eigen::MatrixXd& m);

  const std::string& data() const { return data_; }
  std::string Release() { return std::move(data_); }

 private:
  std::string data_;
};

// REQUIRES: the viewed bytes outlive the reader.
class ByteReader {
 public:
  // `what` names the object being decoded, for error messages ("policy file", "LOF model").
  ByteReader(absl::string_view data, std::string what) : data_(data), what_(std::move(what)) {}

  absl::StatusOr<uint32_t> U32();
  absl::StatusOr<uint64_t> U64();
  absl::StatusOr<double> F64();
  absl::StatusOr<std::string> Bytes();
  absl::StatusOr<Eigen::VectorXd> Vector();
  absl::StatusOr<Eigen::MatrixXd> Matrix();

  // Checks a fixed magic string at the current position.
  absl::Status ExpectMagic(absl::string_view magic);
  // OK only when every byte was consumed (trailing garbage means a different or corrupt file).
  absl::Status ExpectEnd() const;

  size_t remaining() const { return data_.size() - pos_; }
  absl::Status Error(absl::string_view detail) const;

 private:
  absl::Status Need(size_t n) const;

  absl::string_view data_;
  size_t pos_ = 0;
  std::string what_;
};

}  // namespace tif


namespace tif {

// Appends a 64-bit FNV-1a checksum of `body`, so that corruption anywhere in a file is detected
// before any field is trusted.
std::string SealWithChecksum(std::string body);
// Verifies and strips the checksum; DATA_LOSS naming `what` when it is missing or wrong.
absl::StatusOr<absl::string_view> OpenSealed(absl::string_view sealed, absl::string_view what);

}  // namespace tif

#endif  // TIF_MODELS_BYTE_IO_H_
