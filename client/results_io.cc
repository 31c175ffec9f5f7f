#include "client/results_io.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <type_traits>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"

namespace tif::client {
namespace {

using nlohmann::json;

constexpr char kFormat[] = "tif-evaluation-results/1";

json DetectionToJson(const DetectionCounts& d) {
  return {{"true_positives", d.true_positives},
          {"false_positives", d.false_positives},
          {"true_negatives", d.true_negatives},
          {"false_negatives", d.false_negatives},
          {"longest_false_alarm_run", d.longest_false_alarm_run},
          {"false_alarm_runs", d.false_alarm_runs},
          {"precision", d.precision()},
          {"recall", d.recall()},
          {"f1", d.f1()},
          {"accuracy", d.accuracy()},
          {"false_positive_rate", d.false_positive_rate()}};
}

json ArmToJson(const ScenarioResult& r, const ArmResult& a) {
  json j = {{"arm", a.arm},
            {"episodes", a.episodes},
            {"mean_formation_error", a.mean_formation_error},
            {"steady_formation_error", a.steady_formation_error},
            {"min_separation", a.min_separation},
            {"collisions", a.collisions},
            {"improvement_percent", r.ImprovementPercent(a.arm)},
            {"episode_errors", a.episode_errors}};
  if (a.has_detection) j["detection"] = DetectionToJson(a.detection);
  return j;
}

// The parameters of the kinds and the process added after the first files were written: files
// without them hold none of those kinds, so the defaults read back stand for them.
json LaterCompromiseFields(const sim::CompromiseSpec& c) {
  json j = {{"drift_m_per_step", c.drift_m_per_step},
            {"ar1_rho", c.ar1_rho},
            {"replay_delay", c.replay_delay},
            {"spoof_velocity", c.spoof_velocity},
            {"mimic_acceleration", c.mimic_acceleration},
            {"mimic_max_velocity", c.mimic_max_velocity},
            {"dt", c.dt},
            {"takeover_first", c.takeover_first},
            {"takeover_last", c.takeover_last},
            {"takeover_senders", c.takeover_senders}};
  if (c.ar1_position_m.has_value()) j["ar1_position_m"] = *c.ar1_position_m;
  return j;
}

void ReadLaterCompromiseFields(const json& j, sim::CompromiseSpec& c) {
  auto read = [&j](const char* field, auto& value) {
    if (j.contains(field)) value = j.at(field).get<std::decay_t<decltype(value)>>();
  };
  read("drift_m_per_step", c.drift_m_per_step);
  read("ar1_rho", c.ar1_rho);
  read("replay_delay", c.replay_delay);
  read("spoof_velocity", c.spoof_velocity);
  read("mimic_acceleration", c.mimic_acceleration);
  read("mimic_max_velocity", c.mimic_max_velocity);
  read("dt", c.dt);
  read("takeover_first", c.takeover_first);
  read("takeover_last", c.takeover_last);
  read("takeover_senders", c.takeover_senders);
  if (j.contains("ar1_position_m")) c.ar1_position_m = j.at("ar1_position_m").get<double>();
}

json ScenarioToJson(const ScenarioResult& r) {
  const sim::CompromiseSpec& c = r.spec.compromise;
  json arms = json::array();
  for (const auto& a : r.arms) arms.push_back(ArmToJson(r, a));
  json j = {{"grid_index", r.grid_index},
            {"name", r.spec.Name()},
            {"type", sim::CompromiseTypeName(c.type)},
            {"rate", c.rate},
            {"process", sim::CompromiseProcessName(c.process)},
            {"mean_burst_length", c.mean_burst_length},
            {"faulty_agent", c.faulty_agent},
            {"offset_m", c.offset_m},
            {"noise_position_m", c.noise_position_m},
            {"noise_velocity", c.noise_velocity},
            {"random_position_m", c.random_position_m},
            {"random_velocity", c.random_velocity},
            {"detector", r.spec.detector},
            {"configuration", r.spec.configuration},
            {"recovery", RecoveryMethodName(r.spec.recovery)},
            {"oracle_share", r.OracleShare()},
            {"arms", arms}};
  j.update(LaterCompromiseFields(c));
  return j;
}

// Parses one scenario; throws nlohmann's exceptions on missing or mistyped fields, and a
// std::invalid_argument on bad names.
ScenarioResult ScenarioFromJson(const json& j) {
  auto check = [](const auto& status_or) {
    if (!status_or.ok()) throw std::invalid_argument(std::string(status_or.status().message()));
    return *status_or;
  };
  ScenarioResult r;
  r.grid_index = j.at("grid_index").get<int>();
  sim::CompromiseSpec& c = r.spec.compromise;
  c.type = check(sim::CompromiseTypeByName(j.at("type").get<std::string>()));
  c.rate = j.at("rate").get<double>();
  c.process = check(sim::CompromiseProcessByName(j.at("process").get<std::string>()));
  c.mean_burst_length = j.at("mean_burst_length").get<double>();
  c.faulty_agent = j.at("faulty_agent").get<bool>();
  c.offset_m = j.at("offset_m").get<double>();
  c.noise_position_m = j.at("noise_position_m").get<double>();
  c.noise_velocity = j.at("noise_velocity").get<double>();
  c.random_position_m = j.at("random_position_m").get<double>();
  c.random_velocity = j.at("random_velocity").get<double>();
  ReadLaterCompromiseFields(j, c);
  r.spec.detector = j.at("detector").get<std::string>();
  r.spec.configuration = j.at("configuration").get<std::string>();
  r.spec.recovery = check(RecoveryMethodByName(j.at("recovery").get<std::string>()));
  for (const auto& ja : j.at("arms")) {
    ArmResult a;
    a.arm = ja.at("arm").get<std::string>();
    a.episodes = ja.at("episodes").get<int>();
    a.mean_formation_error = ja.at("mean_formation_error").get<double>();
    a.steady_formation_error = ja.at("steady_formation_error").get<double>();
    a.min_separation = ja.at("min_separation").get<double>();
    a.collisions = ja.at("collisions").get<int>();
    a.episode_errors = ja.at("episode_errors").get<std::vector<double>>();
    if (ja.contains("detection")) {
      const json& d = ja.at("detection");
      a.has_detection = true;
      a.detection.true_positives = d.at("true_positives").get<int64_t>();
      a.detection.false_positives = d.at("false_positives").get<int64_t>();
      a.detection.true_negatives = d.at("true_negatives").get<int64_t>();
      a.detection.false_negatives = d.at("false_negatives").get<int64_t>();
      a.detection.longest_false_alarm_run = d.at("longest_false_alarm_run").get<int64_t>();
      a.detection.false_alarm_runs = d.at("false_alarm_runs").get<int64_t>();
    }
    r.arms.push_back(std::move(a));
  }
  return r;
}

json KalmanToJson(const KalmanCalibration& k) {
  json sweep = json::array();
  for (const auto& l : k.sweep) {
    sweep.push_back({{"continuous_process_noise", l.continuous_process_noise},
                     {"acceleration_std", l.acceleration_std},
                     {"rejection_rate", l.rejection_rate}});
  }
  return {{"calibrated", k.calibrated},
          {"budget", k.budget},
          {"within_budget", k.within_budget},
          {"dt", k.options.dt},
          {"acceleration_std", k.options.acceleration_std},
          {"position_std", k.options.position_std},
          {"velocity_std", k.options.velocity_std},
          {"gate", k.options.gate},
          {"gate_3d", k.options.gate_3d},
          {"continuous_process_noise", k.options.continuous_process_noise},
          {"rejection_rate", k.rejection_rate},
          {"below_acceleration_std", k.below_acceleration_std},
          {"below_rejection_rate", k.below_rejection_rate},
          {"flights", k.flights},
          {"messages", k.messages},
          {"sweep", sweep}};
}

KalmanCalibration KalmanFromJson(const json& j) {
  KalmanCalibration k;
  k.calibrated = j.at("calibrated").get<bool>();
  k.budget = j.at("budget").get<double>();
  k.within_budget = j.at("within_budget").get<bool>();
  k.options.dt = j.at("dt").get<double>();
  k.options.acceleration_std = j.at("acceleration_std").get<double>();
  k.options.position_std = j.at("position_std").get<double>();
  k.options.velocity_std = j.at("velocity_std").get<double>();
  k.options.gate = j.at("gate").get<double>();
  k.options.gate_3d = j.at("gate_3d").get<double>();
  k.options.continuous_process_noise = j.at("continuous_process_noise").get<bool>();
  k.rejection_rate = j.at("rejection_rate").get<double>();
  k.below_acceleration_std = j.at("below_acceleration_std").get<double>();
  k.below_rejection_rate = j.at("below_rejection_rate").get<double>();
  k.flights = j.at("flights").get<int>();
  k.messages = j.at("messages").get<int64_t>();
  for (const auto& s : j.at("sweep")) {
    k.sweep.push_back({s.at("continuous_process_noise").get<bool>(),
                       s.at("acceleration_std").get<double>(),
                       s.at("rejection_rate").get<double>()});
  }
  return k;
}

}  // namespace

std::string ResultsToJson(const EvaluationResults& results) {
  json scenarios = json::array();
  for (const auto& r : results.scenarios) scenarios.push_back(ScenarioToJson(r));
  json j = {{"format", kFormat},
            {"command_line", results.command_line},
            {"grid_size", results.grid_size},
            {"swarm", {{"drones", results.num_agents}, {"spatial_dims", results.spatial_dims}}},
            {"shard", {{"index", results.shard.index}, {"count", results.shard.count}}},
            {"scenarios", scenarios}};
  if (results.kalman_gate) j["kalman_gate"] = KalmanToJson(*results.kalman_gate);
  return j.dump(1) + "\n";
}

absl::StatusOr<EvaluationResults> ResultsFromJson(const std::string& text,
                                                  const std::string& source) {
  try {
    const json j = json::parse(text);
    if (j.at("format").get<std::string>() != kFormat) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": format '",
                                                     j.at("format").get<std::string>(),
                                                     "' (expected '", kFormat, "')"));
    }
    EvaluationResults results;
    results.command_line = j.at("command_line").get<std::string>();
    results.grid_size = j.at("grid_size").get<int>();
    if (j.contains("swarm")) {
      results.num_agents = j.at("swarm").at("drones").get<int>();
      results.spatial_dims = j.at("swarm").at("spatial_dims").get<int>();
    }
    results.shard.index = j.at("shard").at("index").get<int>();
    results.shard.count = j.at("shard").at("count").get<int>();
    for (const auto& s : j.at("scenarios")) results.scenarios.push_back(ScenarioFromJson(s));
    if (j.contains("kalman_gate")) results.kalman_gate = KalmanFromJson(j.at("kalman_gate"));
    return results;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": not an evaluation results file (", e.what(), ")"));
  }
}

absl::StatusOr<EvaluationResults> MergeShards(const std::vector<EvaluationResults>& shards) {
  if (shards.empty()) return absl::InvalidArgumentError("merge: no shard outputs given");
  const EvaluationResults& first = shards.front();
  EvaluationResults merged;
  merged.command_line = first.command_line;
  merged.grid_size = first.grid_size;
  merged.num_agents = first.num_agents;
  merged.spatial_dims = first.spatial_dims;
  // Every shard tunes the gate on the same baseline: the first shard that ran a scenario says.
  for (const auto& s : shards) {
    if (s.kalman_gate && !merged.kalman_gate) merged.kalman_gate = s.kalman_gate;
  }
  std::set<int> seen_shards;
  std::map<int, const ScenarioResult*> by_index;
  for (const auto& s : shards) {
    if (s.command_line != first.command_line || s.grid_size != first.grid_size ||
        s.shard.count != first.shard.count) {
      return absl::FailedPreconditionError(absl::StrCat(
          "merge: shard ", s.shard.index, "/", s.shard.count,
          " comes from a different run (command line, grid size or shard count differ from shard ",
          first.shard.index, "/", first.shard.count, ")"));
    }
    if (!seen_shards.insert(s.shard.index).second) {
      return absl::FailedPreconditionError(
          absl::StrCat("merge: shard ", s.shard.index, "/", s.shard.count, " given twice"));
    }
    for (const auto& r : s.scenarios) {
      if (!s.shard.Owns(r.grid_index) || !by_index.emplace(r.grid_index, &r).second) {
        return absl::FailedPreconditionError(absl::StrCat(
            "merge: scenario ", r.grid_index, " (", r.spec.Name(), ") does not belong to shard ",
            s.shard.index, "/", s.shard.count, " or appears twice"));
      }
    }
  }
  for (int i = 0; i < first.shard.count; ++i) {
    if (!seen_shards.count(i)) {
      return absl::FailedPreconditionError(
          absl::StrCat("merge: shard ", i, "/", first.shard.count, " is missing"));
    }
  }
  for (int i = 0; i < merged.grid_size; ++i) {
    auto it = by_index.find(i);
    if (it == by_index.end()) {
      return absl::FailedPreconditionError(
          absl::StrCat("merge: scenario ", i, " of ", merged.grid_size, " is in no shard"));
    }
    merged.scenarios.push_back(*it->second);
  }
  return merged;
}

std::string AdaptiveResultsToJson(const AdaptiveResults& results, const std::string& command_line) {
  json arms = json::array();
  for (const AdaptiveArmResult& a : results.arms) {
    json after = json::object();
    for (size_t k = 0; k < AdaptiveReportTimes().size(); ++k) {
      const std::string key = absl::StrCat(AdaptiveReportTimes()[k], "s");
      after[key] = std::isnan(a.mean_displacement[k])
                       ? json(nullptr)
                       : json{{"mean_m", a.mean_displacement[k]}, {"max_m", a.max_displacement[k]}};
    }
    json j = {{"arm", a.arm},
              {"flights", a.flights.episodes},
              {"mean_formation_error", a.flights.mean_formation_error},
              {"episode_errors", a.flights.episode_errors},
              {"lie_after", after},
              {"probes", a.probes}};
    if (a.flights.has_detection) j["detection"] = DetectionToJson(a.flights.detection);
    arms.push_back(std::move(j));
  }
  const AdaptiveAttackOptions& o = results.attack;
  const json out = {{"format", "tif-adaptive-attack/1"},
                    {"command_line", command_line},
                    {"num_agents", results.num_agents},
                    {"spatial_dims", results.spatial_dims},
                    {"dt", results.dt},
                    {"steps", results.steps},
                    {"attack",
                     {{"max_rate", o.max_rate},
                      {"probes", o.probes},
                      {"first_step", o.first_step},
                      {"last_step", o.last_step}}},
                    {"arms", arms}};
  return out.dump(2) + "\n";
}

}  // namespace tif::client
