#include "client/report.h"

#include <filesystem>
#include <functional>
#include <map>
#include <set>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file_io.h"

namespace tif::client {
namespace {

struct Mean {
  double sum = 0;
  int n = 0;
  void Add(double v) {
    sum += v;
    ++n;
  }
  double value() const { return n == 0 ? 0 : sum / n; }
};

// Groups scenarios by a key and averages arm errors, improvements and TIF's detection.
std::string GroupTable(const std::vector<ScenarioResult>& results, const std::string& title,
                       const std::function<std::string(const ScenarioResult&)>& key) {
  std::map<std::string, std::map<std::string, Mean>> groups;
  for (const auto& r : results) {
    auto& g = groups[key(r)];
    for (const auto& arm : r.arms) g[arm.arm].Add(arm.mean_formation_error);
    g["tif_improvement"].Add(r.ImprovementPercent("tif"));
    g["oracle_improvement"].Add(r.ImprovementPercent("oracle"));
    g["oracle_share"].Add(r.OracleShare());
    g["tif_f1"].Add(r.Arm("tif")->detection.f1());
    g["tif_fpr"].Add(r.Arm("tif")->detection.false_positive_rate());
  }
  std::string out = absl::StrCat("| ", title,
                                 " | clean | no filter | TIF | oracle | median gate | Kalman | TIF "
                                 "clean | TIF impr. % | oracle impr. % | TIF share of oracle | "
                                 "TIF F1 | TIF FPR |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& [name, g] : groups) {
    absl::StrAppendFormat(
        &out, "| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %+.1f | %+.1f | %.2f | %.3f | %.3f |\n",
        name, g.at("clean").value(), g.at("no_filter").value(), g.at("tif").value(),
        g.at("oracle").value(), g.at("median_gate").value(), g.at("kalman").value(),
        g.at("tif_clean").value(), g.at("tif_improvement").value(),
        g.at("oracle_improvement").value(), g.at("oracle_share").value(), g.at("tif_f1").value(),
        g.at("tif_fpr").value());
  }
  return out;
}

}  // namespace

std::string HeadlineTable(const std::vector<ScenarioResult>& results) {
  return GroupTable(results, "compromise type (mean formation error, m)", [](const auto& r) {
    return sim::CompromiseTypeName(r.spec.compromise.type);
  });
}

absl::Status WriteReport(const std::string& dir, const std::vector<ScenarioResult>& results,
                         const ReportSettings& settings) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::UnavailableError(absl::StrCat("cannot create ", dir, ": ", ec.message()));
  std::string csv =
      "scenario,type,rate,process,faulty_agent,detector,configuration,recovery,arm,episodes,"
      "mean_formation_error,steady_formation_error,min_separation,collisions,precision,recall,f1,"
      "accuracy,false_positive_rate,longest_false_alarm_run,improvement_percent\n";
  for (const auto& r : results) {
    for (const auto& a : r.arms) {
      absl::StrAppendFormat(
          &csv, "%s,%s,%.3f,%s,%d,%s,%s,%s,%s,%d,%.6f,%.6f,%.6f,%d,%s,%s,%s,%s,%s,%s,%.3f\n",
          r.spec.Name(), sim::CompromiseTypeName(r.spec.compromise.type), r.spec.compromise.rate,
          sim::CompromiseProcessName(r.spec.compromise.process), r.spec.compromise.faulty_agent,
          r.spec.detector, r.spec.configuration, RecoveryMethodName(r.spec.recovery), a.arm,
          a.episodes, a.mean_formation_error, a.steady_formation_error, a.min_separation,
          a.collisions,
          a.has_detection ? absl::StrFormat("%.6f", a.detection.precision()) : "",
          a.has_detection ? absl::StrFormat("%.6f", a.detection.recall()) : "",
          a.has_detection ? absl::StrFormat("%.6f", a.detection.f1()) : "",
          a.has_detection ? absl::StrFormat("%.6f", a.detection.accuracy()) : "",
          a.has_detection ? absl::StrFormat("%.6f", a.detection.false_positive_rate()) : "",
          a.has_detection ? absl::StrCat(a.detection.longest_false_alarm_run) : "",
          r.ImprovementPercent(a.arm));
    }
  }
  std::string md = absl::StrCat(
      "# TIF evaluation report\n\nRepeat with:\n\n```\n", settings.command_line, "\n```\n\n",
      results.size(), " scenarios. Errors are mean formation errors in metres (mean over drones and "
      "steps of the distance to the slot); improvements are relative to no filter on the same "
      "seeds; TIF's share of the oracle's improvement is the ratio of the two improvements.\n\n",
      "## By compromise type\n\n", HeadlineTable(results), "\n## By rate\n\n",
      GroupTable(results, "rate",
                 [](const auto& r) { return absl::StrFormat("%.2f", r.spec.compromise.rate); }),
      "\n## By feature configuration\n\n",
      GroupTable(results, "configuration", [](const auto& r) { return r.spec.configuration; }),
      "\n## By recovery\n\n",
      GroupTable(results, "recovery",
                 [](const auto& r) { return RecoveryMethodName(r.spec.recovery); }),
      "\n## By detector\n\n",
      GroupTable(results, "detector", [](const auto& r) { return r.spec.detector; }),
      "\nEvery scenario and arm is in `scenarios.csv` and `scenarios.json`.\n");
  // The same rows as JSON: one object per scenario with its arms.
  std::string json = "{\"command_line\": \"" + absl::CEscape(settings.command_line) +
                     "\", \"scenarios\": [";
  for (size_t i = 0; i < results.size(); ++i) {
    const auto& r = results[i];
    absl::StrAppendFormat(&json,
                          "%s\n  {\"name\": \"%s\", \"type\": \"%s\", \"rate\": %.3f, "
                          "\"process\": \"%s\", \"faulty_agent\": %s, \"detector\": \"%s\", "
                          "\"configuration\": \"%s\", \"recovery\": \"%s\", "
                          "\"oracle_share\": %.6f, \"arms\": [",
                          i == 0 ? "" : ",", r.spec.Name(),
                          sim::CompromiseTypeName(r.spec.compromise.type), r.spec.compromise.rate,
                          sim::CompromiseProcessName(r.spec.compromise.process),
                          r.spec.compromise.faulty_agent ? "true" : "false", r.spec.detector,
                          r.spec.configuration, RecoveryMethodName(r.spec.recovery),
                          r.OracleShare());
    for (size_t k = 0; k < r.arms.size(); ++k) {
      const auto& a = r.arms[k];
      absl::StrAppendFormat(&json,
                            "%s{\"arm\": \"%s\", \"episodes\": %d, "
                            "\"mean_formation_error\": %.6f, \"steady_formation_error\": %.6f, "
                            "\"min_separation\": %.6f, \"collisions\": %d, "
                            "\"improvement_percent\": %.3f",
                            k == 0 ? "" : ", ", a.arm, a.episodes, a.mean_formation_error,
                            a.steady_formation_error, a.min_separation, a.collisions,
                            r.ImprovementPercent(a.arm));
      if (a.has_detection) {
        absl::StrAppendFormat(&json,
                              ", \"precision\": %.6f, \"recall\": %.6f, \"f1\": %.6f, "
                              "\"accuracy\": %.6f, \"false_positive_rate\": %.6f, "
                              "\"longest_false_alarm_run\": %d",
                              a.detection.precision(), a.detection.recall(), a.detection.f1(),
                              a.detection.accuracy(), a.detection.false_positive_rate(),
                              a.detection.longest_false_alarm_run);
      }
      json += "}";
    }
    json += "]}";
  }
  json += "\n]}\n";
  if (auto s = WriteFileAtomically(dir + "/scenarios.json", json); !s.ok()) return s;
  if (auto s = WriteFileAtomically(dir + "/scenarios.csv", csv); !s.ok()) return s;
  return WriteFileAtomically(dir + "/report.md", md);
}

}  // namespace tif::client
