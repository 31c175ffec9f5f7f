#include "sim/false_positive_report.h"

#include <algorithm>
#include <chrono>
#include <map>

#include "absl/strings/str_format.h"

namespace tif::sim {

absl::StatusOr<std::vector<FalsePositiveRow>> FalsePositiveReport(
    const SwarmBaseline& baseline, const SwarmBaseline& test, const FilterSpec& spec,
    const std::vector<DetectorKind>& kinds, const std::vector<std::string>& configurations,
    const std::function<void(const FalsePositiveRow&)>& on_row) {
  std::vector<FalsePositiveRow> rows;
  const int agents = static_cast<int>(baseline.size());
  for (DetectorKind kind : kinds) {
    for (const std::string& configuration : configurations) {
      FilterSpec s = spec;
      s.detector.kind = kind;
      s.configuration = configuration;
      FalsePositiveRow row;
      row.detector = DetectorKindName(kind);
      row.configuration = configuration;
      int64_t flagged = 0;
      for (int i = 0; i < agents; ++i) {
        const auto started = std::chrono::steady_clock::now();
        auto model = FilterModel::Fit(baseline[i], s);
        if (!model.ok()) return model.status();
        row.fit_seconds +=
            std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count() /
            agents;
        row.feature_dimension = (*model)->feature_dimension();
        row.baseline_vectors = (*model)->baseline_vectors();
        AgentFilter filter(*model);
        for (const Episode& episode : test[i]) {
          filter.Reset();
          std::map<int, int> run;  // current false-alarm run per sender
          for (const Frame& frame : episode) {
            auto verdict = filter.Filter(frame);
            if (!verdict.ok()) return verdict.status();
            for (const MessageVerdict& m : verdict->messages) {
              ++row.test_messages;
              if (!m.trusted) {
                ++flagged;
                row.longest_false_alarm_run =
                    std::max<double>(row.longest_false_alarm_run, ++run[m.sender]);
              } else {
                run[m.sender] = 0;
              }
            }
          }
        }
      }
      row.false_positive_rate =
          row.test_messages > 0 ? static_cast<double>(flagged) / row.test_messages : 0;
      if (on_row) on_row(row);
      rows.push_back(row);
    }
  }
  return rows;
}

std::string FormatFalsePositiveTable(const std::vector<FalsePositiveRow>& rows) {
  std::string out = absl::StrFormat("| %-11s | %-21s | %3s | %8s | %8s | %7s | %9s | %7s |\n",
                                    "detector", "configuration", "dim", "baseline", "messages",
                                    "FPR %", "max run", "fit s");
  out += "|-------------|-----------------------|-----|----------|----------|---------|-----------|"
         "---------|\n";
  for (const auto& r : rows) {
    out += absl::StrFormat("| %-11s | %-21s | %3d | %8d | %8d | %7.2f | %9.0f | %7.2f |\n",
                           r.detector, r.configuration, r.feature_dimension, r.baseline_vectors,
                           r.test_messages, 100 * r.false_positive_rate,
                           r.longest_false_alarm_run, r.fit_seconds);
  }
  return out;
}

}  // namespace tif::sim
