#include "client/report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/plots.h"
#include "common/file_io.h"

namespace tif::client {
namespace {

// Mean and sample standard deviation of a set of values.
struct Stat {
  std::vector<double> values;
  void Add(double v) { values.push_back(v); }
  double mean() const {
    if (values.empty()) return 0;
    double sum = 0;
    for (double v : values) sum += v;
    return sum / values.size();
  }
  double std() const {
    if (values.size() < 2) return 0;
    const double m = mean();
    double ss = 0;
    for (double v : values) ss += (v - m) * (v - m);
    return std::sqrt(ss / (values.size() - 1));
  }
};

using Key = std::function<std::string(const ScenarioResult&)>;

// TIF's share of the oracle's improvement over a group: the ratio of the mean improvements (a
// mean of per-scenario ratios explodes where the oracle barely improves anything, e.g. freezes).
double Share(const Stat& tif_improvement, const Stat& oracle_improvement) {
  const double oracle = oracle_improvement.mean();
  return std::abs(oracle) < 1e-9 ? 0.0 : tif_improvement.mean() / oracle;
}

std::string TypeKey(const ScenarioResult& r) { return sim::CompromiseTypeName(r.spec.compromise.type); }
std::string RateKey(const ScenarioResult& r) { return absl::StrFormat("%.2f", r.spec.compromise.rate); }
std::string ProcessKey(const ScenarioResult& r) {
  return absl::StrCat(sim::CompromiseProcessName(r.spec.compromise.process),
                      r.spec.compromise.faulty_agent ? " (faulty agent)" : " (per link)");
}

// Groups scenarios by a key and averages arm errors, improvements and TIF's detection.
std::string GroupTable(const std::vector<ScenarioResult>& results, const std::string& title,
                       const Key& key) {
  std::map<std::string, std::map<std::string, Stat>> groups;
  for (const auto& r : results) {
    auto& g = groups[key(r)];
    for (const auto& arm : r.arms) g[arm.arm].Add(arm.mean_formation_error);
    g["tif_improvement"].Add(r.ImprovementPercent("tif"));
    g["oracle_improvement"].Add(r.ImprovementPercent("oracle"));
    g["tif_f1"].Add(r.Arm("tif")->detection.f1());
    g["tif_fpr"].Add(r.Arm("tif")->detection.false_positive_rate());
  }
  std::string out = absl::StrCat(
      "| ", title,
      " | clean | no filter | TIF | oracle | median gate | Kalman | TIF clean | TIF impr. % | "
      "oracle impr. % | TIF share of oracle (ratio of means) | TIF F1 | TIF FPR |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& [name, g] : groups) {
    absl::StrAppendFormat(
        &out, "| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %+.1f | %+.1f | %.2f | %.3f | %.3f |\n",
        name, g.at("clean").mean(), g.at("no_filter").mean(), g.at("tif").mean(),
        g.at("oracle").mean(), g.at("median_gate").mean(), g.at("kalman").mean(),
        g.at("tif_clean").mean(), g.at("tif_improvement").mean(),
        g.at("oracle_improvement").mean(), Share(g.at("tif_improvement"), g.at("oracle_improvement")),
        g.at("tif_f1").mean(),
        g.at("tif_fpr").mean());
  }
  return out;
}

// The paper's Table 2 form: groups ranked by TIF's average F1, with standard deviations over
// scenarios, and the false-positive rate on the clean channel (tif_clean).
std::string RankingTable(const std::vector<ScenarioResult>& results, const std::string& title,
                         const Key& key) {
  struct Row {
    Stat f1, accuracy, precision, recall, clean_fpr;
  };
  std::map<std::string, Row> rows;
  for (const auto& r : results) {
    Row& row = rows[key(r)];
    const DetectionCounts& d = r.Arm("tif")->detection;
    row.f1.Add(d.f1());
    row.accuracy.Add(d.accuracy());
    row.precision.Add(d.precision());
    row.recall.Add(d.recall());
    row.clean_fpr.Add(r.Arm("tif_clean")->detection.false_positive_rate());
  }
  std::vector<std::pair<std::string, Row>> ranked(rows.begin(), rows.end());
  std::stable_sort(ranked.begin(), ranked.end(),
                   [](const auto& a, const auto& b) { return a.second.f1.mean() > b.second.f1.mean(); });
  std::string out = absl::StrCat("| rank | ", title,
                                 " | scenarios | F1 (mean ± std) | accuracy (mean ± std) | "
                                 "precision | recall | FPR, clean channel |\n"
                                 "|---|---|---|---|---|---|---|---|\n");
  for (size_t i = 0; i < ranked.size(); ++i) {
    const Row& row = ranked[i].second;
    absl::StrAppendFormat(&out, "| %d | %s | %d | %.3f ± %.3f | %.3f ± %.3f | %.3f | %.3f | %.3f |\n",
                          i + 1, ranked[i].first, row.f1.values.size(), row.f1.mean(),
                          row.f1.std(), row.accuracy.mean(), row.accuracy.std(),
                          row.precision.mean(), row.recall.mean(), row.clean_fpr.mean());
  }
  return out;
}

// What detection loses and what recovery loses: the oracle's improvement is the limit of the
// recovery method; the gap from TIF to it is what detection loses.
std::string RecoveryTable(const std::vector<ScenarioResult>& results) {
  std::map<std::string, std::map<std::string, Stat>> groups;
  for (const auto& r : results) {
    auto& g = groups[RecoveryMethodName(r.spec.recovery)];
    g["tif"].Add(r.Arm("tif")->mean_formation_error);
    g["oracle"].Add(r.Arm("oracle")->mean_formation_error);
    g["tif_improvement"].Add(r.ImprovementPercent("tif"));
    g["oracle_improvement"].Add(r.ImprovementPercent("oracle"));
  }
  std::string out =
      "| recovery | TIF error, m | oracle error, m | TIF impr. % (std) | oracle impr. % = recovery "
      "limit (std) | lost to detection, points |\n|---|---|---|---|---|---|\n";
  for (const auto& [name, g] : groups) {
    absl::StrAppendFormat(&out, "| %s | %.3f | %.3f | %+.1f (%.1f) | %+.1f (%.1f) | %.1f |\n", name,
                          g.at("tif").mean(), g.at("oracle").mean(),
                          g.at("tif_improvement").mean(), g.at("tif_improvement").std(),
                          g.at("oracle_improvement").mean(), g.at("oracle_improvement").std(),
                          g.at("oracle_improvement").mean() - g.at("tif_improvement").mean());
  }
  return out;
}

// TIF's cost on a clean channel (paper RQ1), per fitted detector: extra formation error, the
// false-positive rate on episodes never used for fitting, and false-alarm cascades.
std::string NominalCostTable(const std::vector<ScenarioResult>& results) {
  std::map<std::string, const ScenarioResult*> detectors;  // the tif_clean arm is per detector
  for (const auto& r : results) {
    detectors.emplace(absl::StrCat(r.spec.detector, " / ", r.spec.configuration, " / ",
                                   RecoveryMethodName(r.spec.recovery)),
                      &r);
  }
  std::string out =
      "| detector / configuration / recovery | clean error, m | TIF clean error, m | extra error % "
      "| FPR | longest false-alarm run | runs of >= 2 |\n|---|---|---|---|---|---|---|\n";
  for (const auto& [name, r] : detectors) {
    const ArmResult* clean = r->Arm("clean");
    const ArmResult* tif = r->Arm("tif_clean");
    absl::StrAppendFormat(
        &out, "| %s | %.3f | %.3f | %+.1f | %.3f | %d | %d |\n", name, clean->mean_formation_error,
        tif->mean_formation_error,
        100.0 * (tif->mean_formation_error - clean->mean_formation_error) /
            clean->mean_formation_error,
        tif->detection.false_positive_rate(), tif->detection.longest_false_alarm_run,
        tif->detection.false_alarm_runs);
  }
  return out;
}

// Ordered distinct keys of the results, in order of first appearance.
std::vector<std::string> Keys(const std::vector<ScenarioResult>& results, const Key& key) {
  std::vector<std::string> keys;
  for (const auto& r : results) {
    if (std::find(keys.begin(), keys.end(), key(r)) == keys.end()) keys.push_back(key(r));
  }
  return keys;
}

// Mean of `value` over the scenarios whose key is each of `categories` (and whose series key,
// when given, is `series`).
std::vector<double> MeansBy(const std::vector<ScenarioResult>& results,
                            const std::vector<std::string>& categories, const Key& key,
                            const std::function<double(const ScenarioResult&)>& value,
                            const Key& series_key = nullptr, const std::string& series = "") {
  std::vector<double> means;
  for (const auto& c : categories) {
    Stat s;
    for (const auto& r : results) {
      if (key(r) == c && (!series_key || series_key(r) == series)) s.Add(value(r));
    }
    means.push_back(s.values.empty() ? NAN : s.mean());
  }
  return means;
}

// Figure 1: mean formation error by compromise type, the arms side by side.
BarChart ErrorByType(const std::vector<ScenarioResult>& results) {
  BarChart chart{"Formation error by compromise type", "mean formation error (m)",
                 Keys(results, TypeKey), {}};
  for (const std::string arm : {"clean", "no_filter", "tif", "oracle", "median_gate", "kalman"}) {
    chart.series.push_back({arm, MeansBy(results, chart.categories, TypeKey, [&](const auto& r) {
                              return r.Arm(arm)->mean_formation_error;
                            })});
  }
  return chart;
}

// Figure 2: TIF's improvement over no filter by compromise type, one bar per rate.
BarChart ImprovementByTypeAndRate(const std::vector<ScenarioResult>& results) {
  BarChart chart{"TIF improvement over no filter", "formation error improvement (%)",
                 Keys(results, TypeKey), {}};
  for (const auto& rate : Keys(results, RateKey)) {
    chart.series.push_back(
        {"rate " + rate,
         MeansBy(results, chart.categories, TypeKey,
                 [](const auto& r) { return r.ImprovementPercent("tif"); }, RateKey, rate)});
  }
  return chart;
}

// Detection F1 by feature configuration, one bar per detector.
BarChart F1ByConfiguration(const std::vector<ScenarioResult>& results) {
  const Key configuration = [](const ScenarioResult& r) { return r.spec.configuration; };
  const Key detector = [](const ScenarioResult& r) { return r.spec.detector; };
  BarChart chart{"Detection F1 by feature configuration", "F1", Keys(results, configuration), {}};
  for (const auto& d : Keys(results, detector)) {
    chart.series.push_back({d, MeansBy(results, chart.categories, configuration,
                                       [](const auto& r) { return r.Arm("tif")->detection.f1(); },
                                       detector, d)});
  }
  return chart;
}

std::string Csv(const std::vector<ScenarioResult>& results) {
  std::string csv =
      "scenario,type,rate,process,faulty_agent,detector,configuration,recovery,arm,episodes,"
      "mean_formation_error,steady_formation_error,min_separation,collisions,precision,recall,f1,"
      "accuracy,false_positive_rate,longest_false_alarm_run,improvement_percent\n";
  for (const auto& r : results) {
    for (const auto& a : r.arms) {
      auto detection = [&](double v) { return a.has_detection ? absl::StrFormat("%.6f", v) : ""; };
      absl::StrAppendFormat(
          &csv, "%s,%s,%.3f,%s,%d,%s,%s,%s,%s,%d,%.6f,%.6f,%.6f,%d,%s,%s,%s,%s,%s,%s,%.3f\n",
          r.spec.Name(), sim::CompromiseTypeName(r.spec.compromise.type), r.spec.compromise.rate,
          sim::CompromiseProcessName(r.spec.compromise.process), r.spec.compromise.faulty_agent,
          r.spec.detector, r.spec.configuration, RecoveryMethodName(r.spec.recovery), a.arm,
          a.episodes, a.mean_formation_error, a.steady_formation_error, a.min_separation,
          a.collisions, detection(a.detection.precision()), detection(a.detection.recall()),
          detection(a.detection.f1()), detection(a.detection.accuracy()),
          detection(a.detection.false_positive_rate()),
          a.has_detection ? absl::StrCat(a.detection.longest_false_alarm_run) : "",
          r.ImprovementPercent(a.arm));
    }
  }
  return csv;
}

std::string MethodKey(const ScenarioResult& r) {
  return absl::StrCat(r.spec.detector, "/", r.spec.configuration, "/",
                      RecoveryMethodName(r.spec.recovery));
}

struct DetectionCell {
  Stat error, f1, precision, recall, fpr;
  void Add(const ArmResult& a) {
    error.Add(a.mean_formation_error);
    f1.Add(a.detection.f1());
    precision.Add(a.detection.precision());
    recall.Add(a.detection.recall());
    fpr.Add(a.detection.false_positive_rate());
  }
};

// The detection table in markdown: a row per (type, process), a cell per column (the error alone
// for no filter, with detection figures for every arm that judges messages).
std::string DetectionMarkdown(
    const std::map<std::string, std::map<std::string, DetectionCell>>& rows,
    const std::vector<std::string>& columns) {
  using Cell = DetectionCell;
  std::string out = "| type, process |";
  std::string rule = "|---|";
  for (const std::string& c : columns) {
    absl::StrAppend(&out, " ", c, " |");
    absl::StrAppend(&rule, "---|");
  }
  absl::StrAppend(&out, "\n", rule, "\n");
  for (const auto& [row, cells] : rows) {
    absl::StrAppend(&out, "| ", row, " |");
    for (const std::string& c : columns) {
      const auto it = cells.find(c);
      if (it == cells.end()) {
        absl::StrAppend(&out, " |");
      } else if (c == "no_filter") {
        absl::StrAppendFormat(&out, " %.3f |", it->second.error.mean());
      } else {
        const Cell& x = it->second;
        absl::StrAppendFormat(&out, " %.3f · F1 %.3f · P %.2f R %.2f · FPR %.1f%% |",
                              x.error.mean(), x.f1.mean(), x.precision.mean(), x.recall.mean(),
                              100 * x.fpr.mean());
      }
    }
    absl::StrAppend(&out, "\n");
  }
  return out;
}

// Every arm that judges messages, side by side per (type, process): TIF once per method (the
// default next to the paper's), the plain gates and the oracle once per compromise.
std::string DetectionTable(const std::vector<ScenarioResult>& results) {
  const std::vector<std::string> methods = Keys(results, MethodKey);
  const std::vector<std::string> baselines = {"kalman", "median_gate"};
  using Cell = DetectionCell;
  // row -> column -> cell; gates and no filter are counted once per compromise.
  std::map<std::string, std::map<std::string, Cell>> rows;
  std::map<std::string, std::set<std::string>> seen;
  for (const auto& r : results) {
    const std::string row = absl::StrCat(TypeKey(r), ", ", ProcessKey(r));
    const std::string compromise = r.spec.Name().substr(0, r.spec.Name().find('/'));
    rows[row][absl::StrCat("TIF ", MethodKey(r))].Add(*r.Arm("tif"));
    if (seen[compromise].insert("gates").second) {
      for (const std::string& b : baselines) rows[row][b].Add(*r.Arm(b));
      rows[row]["no_filter"].Add(*r.Arm("no_filter"));
    }
    const std::string oracle = absl::StrCat("oracle ", RecoveryMethodName(r.spec.recovery));
    if (seen[compromise].insert(oracle).second) rows[row][oracle].Add(*r.Arm("oracle"));
  }
  std::vector<std::string> columns = {"no_filter"};
  for (const std::string& m : methods) columns.push_back(absl::StrCat("TIF ", m));
  for (const std::string& b : baselines) columns.push_back(b);
  std::set<std::string> oracles;
  for (const auto& [row, cells] : rows) {
    for (const auto& [column, cell] : cells) {
      if (column.rfind("oracle ", 0) == 0) oracles.insert(column);
    }
  }
  columns.insert(columns.end(), oracles.begin(), oracles.end());
  return DetectionMarkdown(rows, columns);
}

}  // namespace

std::string HeadlineTable(const std::vector<ScenarioResult>& results) {
  return GroupTable(results, "compromise type (mean formation error, m)", TypeKey);
}

namespace {

// The processes the targets table has columns for: independent and bursts always, takeover
// when a run has it (so reports of runs without it keep their columns).
constexpr int kProcesses = 3;
int ProcessIndex(const ScenarioResult& r) {
  switch (r.spec.compromise.process) {
    case sim::CompromiseProcess::kIndependent: return 0;
    case sim::CompromiseProcess::kBursts: return 1;
    case sim::CompromiseProcess::kTakeover: return 2;
  }
  return 0;
}

int ProcessColumns(const std::vector<ScenarioResult>& results) {
  for (const auto& r : results) {
    if (r.spec.compromise.process == sim::CompromiseProcess::kTakeover) return 3;
  }
  return 2;
}

// What the targets table says about one method over a set of scenarios.
struct MethodRow {
  Stat f1[kProcesses], improvement[kProcesses], oracle_improvement[kProcesses], clean_fpr,
      nominal_cost;
  std::map<std::string, Stat> f1_by_type;
  int worse_than_none = 0, scenarios = 0;
  std::map<std::string, Stat> tif_by_type_process, kalman_by_type_process;
};

std::map<std::string, MethodRow> SummariseMethods(const std::vector<ScenarioResult>& results) {
  std::map<std::string, MethodRow> rows;
  for (const auto& r : results) {
    MethodRow& row = rows[MethodKey(r)];
    const int process = ProcessIndex(r);
    row.f1[process].Add(r.Arm("tif")->detection.f1());
    row.improvement[process].Add(r.ImprovementPercent("tif"));
    row.oracle_improvement[process].Add(r.ImprovementPercent("oracle"));
    row.clean_fpr.Add(r.Arm("tif_clean")->detection.false_positive_rate());
    row.nominal_cost.Add(100 * (r.Arm("tif_clean")->mean_formation_error /
                                    r.Arm("clean")->mean_formation_error -
                                1));
    row.f1_by_type[TypeKey(r)].Add(r.Arm("tif")->detection.f1());
    const std::string tp = absl::StrCat(TypeKey(r), ProcessKey(r));
    row.tif_by_type_process[tp].Add(r.Arm("tif")->mean_formation_error);
    row.kalman_by_type_process[tp].Add(r.Arm("kalman")->mean_formation_error);
    row.worse_than_none +=
        r.Arm("tif")->mean_formation_error > r.Arm("no_filter")->mean_formation_error ? 1 : 0;
    ++row.scenarios;
  }
  return rows;
}

std::string F1Cell(const Stat& s) {
  return s.values.empty() ? std::string("-") : absl::StrFormat("%.3f", s.mean());
}

// The cells of the targets table after the method's name, from F1 to the nominal cost, for the
// first `processes` processes.
std::string TargetCells(MethodRow& row, int processes) {
  double lowest = 1;
  for (const auto& [type, f1] : row.f1_by_type) lowest = std::min(lowest, f1.mean());
  int worse_groups = 0;
  for (const auto& [tp, tif] : row.tif_by_type_process) {
    worse_groups += tif.mean() > row.kalman_by_type_process[tp].mean() ? 1 : 0;
  }
  auto share = [](const Stat& tif, const Stat& oracle) {
    return tif.values.empty() ? std::string("-") : absl::StrFormat("%.2f", Share(tif, oracle));
  };
  std::string out;
  for (int p = 0; p < processes; ++p) absl::StrAppend(&out, " ", F1Cell(row.f1[p]), " |");
  absl::StrAppendFormat(&out, " %.3f | %.2f%% |", lowest, 100 * row.clean_fpr.mean());
  for (int p = 0; p < processes; ++p) {
    absl::StrAppend(&out, " ", share(row.improvement[p], row.oracle_improvement[p]), " |");
  }
  absl::StrAppendFormat(&out, " %d of %d | %d of %d | %+.2f |", row.worse_than_none, row.scenarios,
                        worse_groups, static_cast<int>(row.tif_by_type_process.size()),
                        row.nominal_cost.mean());
  return out;
}

constexpr const char* kProcessNames[kProcesses] = {"independent", "bursts", "takeover"};

// The header after the first columns, and its rule for `leading` columns before it.
std::string TargetHeader(int processes, int leading) {
  std::string out;
  for (int p = 0; p < processes; ++p) absl::StrAppend(&out, " mean F1 ", kProcessNames[p], " |");
  absl::StrAppend(&out, " lowest type F1 | clean-channel FPR |");
  for (int p = 0; p < processes; ++p) {
    absl::StrAppend(&out, " share of oracle, ", kProcessNames[p], " |");
  }
  absl::StrAppend(&out,
                  " scenarios worse than no filter | (type, process) groups worse than Kalman |"
                  " nominal cost % |\n|");
  for (int c = 0; c < leading + 2 * processes + 5; ++c) absl::StrAppend(&out, "---|");
  return absl::StrCat(out, "\n");
}

}  // namespace

std::string TargetsTable(const std::vector<ScenarioResult>& results) {
  const int processes = ProcessColumns(results);
  std::string out = absl::StrCat("| method |", TargetHeader(processes, 1));
  for (auto& [method, row] : SummariseMethods(results)) {
    absl::StrAppend(&out, "| ", method, " |", TargetCells(row, processes), "\n");
  }
  return out;
}

namespace {

// How the Kalman gate was set and what it rejects on the baseline, as a paragraph.
std::string KalmanGateSettings(const std::optional<KalmanCalibration>& gate) {
  std::string out;
  if (const auto& k = gate) {
    const KalmanFilter::Options& o = k->options;
    absl::StrAppendFormat(
        &out,
        "%s: white acceleration %.4g (process noise, %s model), position %.4g m and velocity "
        "%.4g m/s (measurement noise), chi-square gate %.2f (2D) / %.2f (3D), dt %g s. ",
        k->calibrated ? "Tuned on the baseline TIF is fitted on" : "Fixed levels (not tuned)",
        o.acceleration_std,
        o.continuous_process_noise ? "continuous, m/s^1.5" : "discrete, m/s^2",
        o.position_std, o.velocity_std, o.gate, o.gate_3d, o.dt);
    absl::StrAppendFormat(&out,
                          "On %d baseline flights (%d messages, replayed as recorded) it rejects "
                          "%.2f%% of the messages (budget %.2f%%%s)",
                          k->flights, k->messages, 100 * k->rejection_rate, 100 * k->budget,
                          k->within_budget ? "" : ", exceeded");
    if (k->calibrated && k->within_budget && k->below_acceleration_std > 0) {
      absl::StrAppendFormat(&out,
                            "; %.4g rejected %.2f%%: the level is the smallest within the "
                            "budget to within a factor %.4f",
                            k->below_acceleration_std, 100 * k->below_rejection_rate,
                            o.acceleration_std / k->below_acceleration_std);
    }
    absl::StrAppend(&out, ". Levels tried (model level: rejected):");
    for (const auto& l : k->sweep) {
      absl::StrAppendFormat(&out, " %s %.4g: %.2f%%;",
                            l.continuous_process_noise ? "continuous" : "discrete",
                            l.acceleration_std, 100 * l.rejection_rate);
    }
    if (!k->sweep.empty()) out.pop_back();
    absl::StrAppend(&out, k->sweep.empty() ? " none.\n\n" : ".\n\n");
  } else {
    absl::StrAppend(&out, "This run did not record how the gate was set.\n\n");
  }
  return out;
}

}  // namespace

std::string KalmanGateSection(const EvaluationResults& run) {
  std::string out = KalmanGateSettings(run.kalman_gate);
  // The gate's detection, once per compromise (its arm does not depend on TIF's method).
  const int processes = ProcessColumns(run.scenarios);
  Stat f1[kProcesses], precision, recall, fpr, clean_fpr;
  std::set<std::string> seen;
  for (const auto& r : run.scenarios) {
    const std::string compromise = r.spec.Name().substr(0, r.spec.Name().find('/'));
    if (!seen.insert(compromise).second) continue;
    const ArmResult* a = r.Arm("kalman");
    if (a == nullptr) continue;
    f1[ProcessIndex(r)].Add(a->detection.f1());
    precision.Add(a->detection.precision());
    recall.Add(a->detection.recall());
    fpr.Add(a->detection.false_positive_rate());
    if (const ArmResult* c = r.Arm("kalman_clean"); c != nullptr && clean_fpr.values.empty()) {
      clean_fpr.Add(c->detection.false_positive_rate());
    }
  }
  absl::StrAppend(&out, "|");
  for (int p = 0; p < processes; ++p) absl::StrAppend(&out, " mean F1 ", kProcessNames[p], " |");
  absl::StrAppend(&out,
                  " precision | recall | false alarms among genuine messages of compromised "
                  "flights | clean-channel FPR |\n|");
  for (int c = 0; c < processes + 4; ++c) absl::StrAppend(&out, "---|");
  absl::StrAppend(&out, "\n|");
  for (int p = 0; p < processes; ++p) absl::StrAppend(&out, " ", F1Cell(f1[p]), " |");
  absl::StrAppendFormat(&out, " %.3f | %.3f | %.2f%% | %s |\n", precision.mean(), recall.mean(),
                        100 * fpr.mean(),
                        clean_fpr.values.empty()
                            ? std::string("-")
                            : absl::StrFormat("%.2f%%", 100 * clean_fpr.mean()));
  return out;
}

std::string CompareTable(const std::vector<EvaluationResults>& runs) {
  int processes = 2;
  for (const EvaluationResults& run : runs) {
    processes = std::max(processes, ProcessColumns(run.scenarios));
  }
  std::string out = "| swarm | method | scenarios |";
  for (int p = 0; p < processes; ++p) {
    absl::StrAppend(&out, " improvement ", kProcessNames[p], " % |");
  }
  absl::StrAppend(&out, TargetHeader(processes, 3 + processes));
  for (const EvaluationResults& run : runs) {
    for (auto& [method, row] : SummariseMethods(run.scenarios)) {
      absl::StrAppendFormat(&out, "| %d drones, %dD | %s | %d |", run.num_agents, run.spatial_dims,
                            method, row.scenarios);
      for (int p = 0; p < processes; ++p) {
        const Stat& s = row.improvement[p];
        absl::StrAppend(&out, " ",
                        s.values.empty() ? std::string("-") : absl::StrFormat("%+.1f", s.mean()),
                        " |");
      }
      absl::StrAppend(&out, TargetCells(row, processes), "\n");
    }
  }
  return out;
}

absl::Status WriteReport(const std::string& dir, const EvaluationResults& run) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::UnavailableError(absl::StrCat("cannot create ", dir, ": ", ec.message()));
  const std::vector<ScenarioResult>& results = run.scenarios;
  const Key configuration = [](const ScenarioResult& r) { return r.spec.configuration; };
  const Key detector = [](const ScenarioResult& r) { return r.spec.detector; };
  const Key recovery = [](const ScenarioResult& r) { return RecoveryMethodName(r.spec.recovery); };
  const std::string slice =
      run.shard.count > 1 ? absl::StrFormat(" (shard %d/%d of a grid of %d: merge the shards for "
                                            "the whole run)",
                                            run.shard.index, run.shard.count, run.grid_size)
                          : "";
  std::string md = absl::StrCat(
      "# TIF evaluation report\n\nRepeat with:\n\n```\n", run.command_line, "\n```\n\n",
      results.size(), " scenarios", slice,
      ". Errors are mean formation errors in metres (mean over drones and steps of the distance "
      "to the slot); improvements are relative to no filter on the same seeds; TIF's share of "
      "the oracle's improvement is the ratio of the two improvements. Detection is scored "
      "message by message against the channel's ground truth (positive = compromised).\n\n",
      "![Formation error by compromise type](fig1_error_by_type.svg)\n\n",
      "![TIF improvement by type and rate](fig2_improvement_by_type_and_rate.svg)\n\n",
      "## Each method against the issue's targets\n\n", TargetsTable(results),
      "\n## The Kalman gate (the `kalman` arm)\n\n", KalmanGateSection(run),
      "\n## Detection and formation error by method, type and process\n\n"
      "Each cell: mean formation error (m) · F1 · precision, recall · false-positive rate "
      "(share of clean messages flagged, under compromise); means over the scenarios of the "
      "group.\n\n",
      DetectionTable(results),
      "\n## Formation error by compromise type (all methods together)\n\n", HeadlineTable(results),
      "\n## Formation error by rate\n\n", GroupTable(results, "rate", RateKey),
      "\n## Formation error by compromise process\n\n", GroupTable(results, "process", ProcessKey),
      "\n## Feature configurations ranked by detection F1 (the paper's Table 2)\n\n",
      RankingTable(results, "configuration", configuration),
      "\n![Detection F1 by feature configuration](fig3_f1_by_configuration.svg)\n\n"
      "## Detectors ranked by detection F1\n\n",
      RankingTable(results, "detector", detector),
      "\n## Recovery methods: what detection loses and what recovery loses\n\n",
      RecoveryTable(results), "\n## Nominal cost: TIF on a clean channel\n\n",
      NominalCostTable(results), "\n## Formation error by feature configuration\n\n",
      GroupTable(results, "configuration", configuration), "\n## Formation error by recovery\n\n",
      GroupTable(results, "recovery", recovery), "\n## Formation error by detector\n\n",
      GroupTable(results, "detector", detector),
      "\nEvery scenario and arm is in `scenarios.csv` and `scenarios.json`.\n");
  const std::vector<std::pair<std::string, std::string>> files = {
      {"scenarios.json", ResultsToJson(run)},
      {"scenarios.csv", Csv(results)},
      {"fig1_error_by_type.svg", RenderSvg(ErrorByType(results))},
      {"fig2_improvement_by_type_and_rate.svg", RenderSvg(ImprovementByTypeAndRate(results))},
      {"fig3_f1_by_configuration.svg", RenderSvg(F1ByConfiguration(results))},
      {"report.md", md}};
  for (const auto& [name, content] : files) {
    if (auto s = WriteFileAtomically(dir + "/" + name, content); !s.ok()) return s;
  }
  return absl::OkStatus();
}

std::string AdaptiveTable(const AdaptiveResults& results) {
  const AdaptiveArmResult* clean = results.Arm("clean");
  const double clean_error = clean != nullptr ? clean->flights.mean_formation_error : 0;
  std::string out = absl::StrFormat(
      "White-box adaptive attacker: %d drones in %dD, %d flights of %d steps (dt %g s), takeover "
      "from a step in [%d, %d), at most %g m/s faster than the truth, %d probes a step\n\n",
      results.num_agents, results.spatial_dims,
      results.arms.empty() ? 0 : results.arms[0].flights.episodes, results.steps, results.dt,
      results.attack.first_step, results.attack.last_step, results.attack.max_rate,
      results.attack.probes);
  out += "| arm | lie after 5 s, m (worst) | after 10 s | after 20 s | formation error, m | x clean "
         "| lie flagged | false alarms |\n|---|---|---|---|---|---|---|---|\n";
  for (const AdaptiveArmResult& a : results.arms) {
    std::string row = absl::StrCat("| ", a.arm);
    for (size_t k = 0; k < a.mean_displacement.size(); ++k) {
      row += std::isnan(a.mean_displacement[k])
                 ? " | -"
                 : absl::StrFormat(" | %.2f (%.2f)", a.mean_displacement[k],
                                   a.max_displacement[k]);
    }
    const DetectionCounts& d = a.flights.detection;
    row += absl::StrFormat(" | %.3f | %.2f", a.flights.mean_formation_error,
                           clean_error > 0 ? a.flights.mean_formation_error / clean_error : 0.0);
    row += a.flights.has_detection
               ? absl::StrFormat(" | %.1f%% | %.2f%% |", 100 * d.recall(),
                                 100 * d.false_positive_rate())
               : std::string(" | - | - |");
    out += row + "\n";
  }
  return out;
}

absl::Status WriteAdaptiveReport(const std::string& dir, const AdaptiveResults& results,
                                 const std::string& command_line) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::UnavailableError(absl::StrCat("cannot create ", dir, ": ", ec.message()));
  const std::string md = absl::StrCat("# The white-box adaptive attacker\n\n", AdaptiveTable(results),
                                      "\nRepeat: `", command_line, "`\n");
  if (auto s = WriteFileAtomically(dir + "/adaptive.md", md); !s.ok()) return s;
  return WriteFileAtomically(dir + "/adaptive.json", AdaptiveResultsToJson(results, command_line));
}

}  // namespace tif::client
