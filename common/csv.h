// Numeric CSV: rows of comma-separated doubles, no header, '#' lines ignored.
#ifndef TIF_COMMON_CSV_H_
#define TIF_COMMON_CSV_H_

#include <string>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace tif {

// INVALID_ARGUMENT naming the line and column for a malformed number, a NaN/Inf or a ragged
// row; an input without rows gives a 0 x 0 matrix.
absl::StatusOr<Eigen::MatrixXd> ParseCsvMatrix(absl::string_view text);
absl::StatusOr<Eigen::MatrixXd> ReadCsvMatrix(const std::string& path);

}  // namespace tif

#endif  // TIF_COMMON_CSV_H_
