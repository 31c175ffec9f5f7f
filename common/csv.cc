#include "common/csv.h"

#include <cmath>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "common/file_io.h"

namespace tif {

absl::StatusOr<Eigen::MatrixXd> ParseCsvMatrix(absl::string_view text) {
  std::vector<double> values;
  int columns = -1;
  int rows = 0;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line.front() == '#') continue;
    int column = 0;
    for (absl::string_view field : absl::StrSplit(line, ',')) {
      ++column;
      double v;
      if (!absl::SimpleAtod(absl::StripAsciiWhitespace(field), &v)) {
        return absl::InvalidArgumentError(absl::StrCat("line ", line_number, " column ", column,
                                                       ": '", field, "' is not a number"));
      }
      if (!std::isfinite(v)) {
        return absl::InvalidArgumentError(absl::StrCat("line ", line_number, " column ", column,
                                                       ": ", field, " is not finite"));
      }
      values.push_back(v);
    }
    if (columns < 0) columns = column;
    if (column != columns) {
      return absl::InvalidArgumentError(absl::StrCat("line ", line_number, " has ", column,
                                                     " values, earlier rows have ", columns));
    }
    ++rows;
  }
  if (rows == 0) return Eigen::MatrixXd(0, 0);
  Eigen::MatrixXd m(rows, columns);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < columns; ++c) m(r, c) = values[static_cast<size_t>(r) * columns + c];
  return m;
}

absl::StatusOr<Eigen::MatrixXd> ReadCsvMatrix(const std::string& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  auto m = ParseCsvMatrix(*text);
  if (!m.ok()) return absl::Status(m.status().code(), absl::StrCat(path, ": ", m.status().message()));
  return m;
}

}  // namespace tif
