// The false-positive rate of every detector and feature configuration on fresh clean episodes:
// fit one filter per drone on a recorded clean baseline, then filter clean episodes never used for
// fitting (other seeds) and count the messages flagged. On a clean channel every flag is false,
// so the count is each configuration's false-alarm rate on data it was not fitted on: the
// contamination sets where a threshold sits on the data it was calibrated on, not the rate it
// gives on fresh, closed-loop data, which is why the rate is measured here rather than assumed.
#ifndef TIF_SIM_FALSE_POSITIVE_REPORT_H_
#define TIF_SIM_FALSE_POSITIVE_REPORT_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/agent_filter.h"
#include "sim/baseline_recorder.h"

namespace tif::sim {

struct FalsePositiveRow {
  std::string detector;
  std::string configuration;
  int feature_dimension = 0;
  int64_t baseline_vectors = 0;  // per drone
  int64_t test_messages = 0;     // over all drones
  double false_positive_rate = 0;
  double longest_false_alarm_run = 0;  // consecutive untrusted clean messages from one sender
  double fit_seconds = 0;              // per drone, mean
};

// `spec` gives everything but the detector kind and configuration, which vary over the rows.
absl::StatusOr<std::vector<FalsePositiveRow>> FalsePositiveReport(
    const SwarmBaseline& baseline, const SwarmBaseline& test, const FilterSpec& spec,
    const std::vector<DetectorKind>& kinds, const std::vector<std::string>& configurations,
    const std::function<void(const FalsePositiveRow&)>& on_row = {});

std::string FormatFalsePositiveTable(const std::vector<FalsePositiveRow>& rows);

}  // namespace tif::sim

#endif  // TIF_SIM_FALSE_POSITIVE_REPORT_H_
