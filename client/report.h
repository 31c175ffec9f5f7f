// The evaluation report: report.md (tables in the paper's form), scenarios.csv (one row per
// scenario and arm), scenarios.json (lossless, client/results_io.h), SVG figures in the style of
// the paper's Figures 1 and 2, and a headline table for the terminal.
#ifndef TIF_CLIENT_REPORT_H_
#define TIF_CLIENT_REPORT_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/evaluation.h"
#include "client/results_io.h"

namespace tif::client {

// Mean formation error by compromise type and arm, TIF and oracle improvements, detection F1.
std::string HeadlineTable(const std::vector<ScenarioResult>& results);
// Per method (detector/configuration/recovery): mean F1 by process, lowest type F1, clean-channel
// false-positive rate, share of the oracle's improvement, scenarios worse than no filter,
// (type, process) groups worse than the Kalman gate, nominal cost.
std::string TargetsTable(const std::vector<ScenarioResult>& results);
// How the Kalman arm's gate was set (levels, baseline rejections, the levels tried) and its
// detection: mean F1 by process, precision, recall, false alarms under compromise, and on a
// clean channel (the kalman_clean arm).
std::string KalmanGateSection(const EvaluationResults& run);
// The targets table of several runs side by side, one row per run and method, with the swarm
// (drones, dimensions) and the mean improvement over no filter: how the figures change with N
// and the dimension (tif-client --compare).
std::string CompareTable(const std::vector<EvaluationResults>& runs);

// Creates `dir` and writes report.md, scenarios.csv, scenarios.json,
// fig1_error_by_type.svg, fig2_improvement_by_type_and_rate.svg and
// fig3_f1_by_configuration.svg there. A shard's report covers only its slice.
absl::Status WriteReport(const std::string& dir, const EvaluationResults& results);

// The adaptive attacker's study (Evaluator::RunAdaptive): per arm, the lie's distance from the
// truth 5, 10 and 20 s into the takeover (mean and worst flight), the formation error and its
// ratio to clean flights, and detection.
std::string AdaptiveTable(const AdaptiveResults& results);
// Creates `dir` and writes adaptive.md (the table, with `command_line` to repeat the run) and
// adaptive.json (the same figures, per arm).
absl::Status WriteAdaptiveReport(const std::string& dir, const AdaptiveResults& results,
                                 const std::string& command_line);

}  // namespace tif::client

#endif  // TIF_CLIENT_REPORT_H_
