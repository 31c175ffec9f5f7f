// The evaluation report: report.md (tables in the paper's form), scenarios.csv (one row per
// scenario and arm), scenarios.json (the same data) and a headline table for the terminal.
#ifndef TIF_CLIENT_REPORT_H_
#define TIF_CLIENT_REPORT_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/evaluation.h"

namespace tif::client {

struct ReportSettings {
  std::string command_line;  // how to repeat the run exactly
};

// Mean formation error by compromise type and arm, TIF and oracle improvements, detection F1.
std::string HeadlineTable(const std::vector<ScenarioResult>& results);

// Creates `dir` and writes report.md, scenarios.csv and scenarios.json there.
absl::Status WriteReport(const std::string& dir, const std::vector<ScenarioResult>& results,
                         const ReportSettings& settings);

}  // namespace tif::client

#endif  // TIF_CLIENT_REPORT_H_
