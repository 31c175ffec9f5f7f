#include "client/grid.h"

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace tif::client {
namespace {

absl::StatusOr<std::vector<std::string>> List(const std::string& what, const std::string& text) {
  std::vector<std::string> items = absl::StrSplit(text, ',', absl::SkipWhitespace());
  if (items.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": empty list (expected comma-separated names)"));
  }
  return items;
}

// Prefixes a parse error with the list it came from.
absl::Status InList(const std::string& what, const absl::Status& s) {
  return absl::InvalidArgumentError(absl::StrCat(what, ": ", s.message()));
}

// The lists as names, checked, in grid order.
struct Lists {
  std::vector<sim::CompromiseType> types;
  std::vector<sim::CompromiseProcess> processes;
  std::vector<double> rates;
  std::vector<std::string> detectors, configurations, recoveries;
};

absl::StatusOr<Lists> ParseLists(const GridOptions& options) {
  auto types = List("types", options.types);
  auto processes = List("process", options.processes);
  auto rates = List("rates", options.rates);
  auto detectors = List("detectors", options.detectors);
  auto configurations = List("configurations", options.configurations);
  auto recoveries = List("recoveries", options.recoveries);
  for (const auto* l : {&types, &processes, &rates, &detectors, &configurations, &recoveries}) {
    if (!l->ok()) return l->status();
  }
  Lists lists{{}, {}, {}, *detectors, *configurations, *recoveries};
  for (const auto& type_name : *types) {
    auto type = sim::CompromiseTypeByName(type_name);
    if (!type.ok()) return InList("types", type.status());
    lists.types.push_back(*type);
  }
  for (const auto& process_name : *processes) {
    auto process = sim::CompromiseProcessByName(process_name);
    if (!process.ok()) return InList("process", process.status());
    lists.processes.push_back(*process);
  }
  for (const auto& rate_text : *rates) {
    double rate;
    if (!absl::SimpleAtod(rate_text, &rate)) {
      return absl::InvalidArgumentError(
          absl::StrCat("rates: '", rate_text, "' is not a number (expected e.g. 0.1,0.2)"));
    }
    lists.rates.push_back(rate);
  }
  return lists;
}

// Appends one compromise's scenarios: every detector x configuration x recovery.
absl::Status AddScenarios(const Lists& lists, const sim::CompromiseSpec& compromise,
                          std::vector<ScenarioSpec>& grid) {
  if (auto s = sim::ValidateCompromise(compromise); !s.ok()) return s;
  for (const auto& detector : lists.detectors) {
    auto kind = DetectorKindByName(detector);
    if (!kind.ok()) return InList("detectors", kind.status());
    const bool dynamics = *kind == DetectorKind::kDynamics;
    // The dynamics detector has one configuration of its own; the feature detectors
    // cannot recover with "model" (the dynamics detector's state).
    const std::vector<std::string> own = {kDynamicsConfiguration};
    for (const auto& configuration : dynamics ? own : lists.configurations) {
      if (auto c = ConfigurationByName(configuration); !c.ok() && !dynamics) {
        return InList("configurations", c.status());
      }
      for (const auto& recovery_name : lists.recoveries) {
        auto recovery = RecoveryMethodByName(recovery_name);
        if (!recovery.ok()) return InList("recoveries", recovery.status());
        if (*recovery == RecoveryMethod::kModel && !dynamics) continue;
        ScenarioSpec spec;
        spec.compromise = compromise;
        spec.detector = detector;
        spec.configuration = configuration;
        spec.recovery = *recovery;
        grid.push_back(spec);
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<ScenarioSpec>> BuildGrid(const GridOptions& options) {
  auto lists = ParseLists(options);
  if (!lists.ok()) return lists.status();
  std::vector<ScenarioSpec> grid;
  for (sim::CompromiseType type : lists->types) {
    for (sim::CompromiseProcess process : lists->processes) {
      // A takeover does not use the rate: one set of scenarios, at rate 0, instead of copies.
      const bool takeover = process == sim::CompromiseProcess::kTakeover;
      const std::vector<double> no_rate = {0.0};
      for (double rate : takeover ? no_rate : lists->rates) {
        sim::CompromiseSpec compromise = options.compromise;
        compromise.type = type;
        compromise.rate = rate;
        compromise.process = process;
        if (auto s = AddScenarios(*lists, compromise, grid); !s.ok()) return s;
      }
    }
  }
  return grid;
}

absl::StatusOr<Shard> ParseShard(const std::string& text) {
  if (text.empty()) return Shard{};
  std::vector<std::string> parts = absl::StrSplit(text, '/');
  Shard shard;
  if (parts.size() != 2 || !absl::SimpleAtoi(parts[0], &shard.index) ||
      !absl::SimpleAtoi(parts[1], &shard.count) || shard.count < 1 || shard.index < 0 ||
      shard.index >= shard.count) {
    return absl::InvalidArgumentError(
        absl::StrCat("shard: '", text, "' (expected i/n with 0 <= i < n, e.g. 0/4)"));
  }
  return shard;
}

}  // namespace tif::client
