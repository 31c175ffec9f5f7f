// An evaluation run's results as JSON (scenarios.json): lossless, so a report can be rebuilt from
// it and shard outputs merged. Derived figures (precision, F1, improvements) are written for
// readers and recomputed on reading, never trusted from the file.
#ifndef TIF_CLIENT_RESULTS_IO_H_
#define TIF_CLIENT_RESULTS_IO_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/evaluation.h"
#include "client/grid.h"

namespace tif::client {

struct EvaluationResults {
  std::string command_line;  // repeats the whole (unsharded) run
  int grid_size = 0;         // scenarios in the whole grid
  Shard shard;               // which slice these are; 0/1 for a whole or merged run
  int num_agents = 3;        // the swarm flown (files written before it was recorded: 3, 2D)
  int spatial_dims = 2;
  std::vector<ScenarioResult> scenarios;  // ascending grid_index
  // How the Kalman arm's gate was set (files written before it was recorded: empty).
  std::optional<KalmanCalibration> kalman_gate;
};

std::string ResultsToJson(const EvaluationResults& results);

// INVALID_ARGUMENT naming `source` and the bad field when the text is not a results file of
// this format.
absl::StatusOr<EvaluationResults> ResultsFromJson(const std::string& text,
                                                  const std::string& source);

// Combines the outputs of shards 0..n-1 of one run into the whole run. FAILED_PRECONDITION when
// they come from different runs (command line, grid size or shard count differ), a shard is
// missing or repeated, or a scenario is missing.
absl::StatusOr<EvaluationResults> MergeShards(const std::vector<EvaluationResults>& shards);

// The adaptive attacker's study as JSON (adaptive.json): its settings, and per arm the
// displacements (null where no flight lasted that long), formation error and detection counts.
std::string AdaptiveResultsToJson(const AdaptiveResults& results, const std::string& command_line);

}  // namespace tif::client

#endif  // TIF_CLIENT_RESULTS_IO_H_
