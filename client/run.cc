#include "client/run.h"

namespace tif::client {

absl::StatusOr<EvaluationResults> RunGrid(Evaluator& evaluator,
                                          const std::vector<ScenarioSpec>& grid, Shard shard,
                                          const std::string& command_line,
                                          const ScenarioDone& on_done) {
  EvaluationResults run;
  run.command_line = command_line;
  run.grid_size = static_cast<int>(grid.size());
  run.num_agents = evaluator.config().num_agents;
  run.spatial_dims = evaluator.config().spatial_dims;
  run.shard = shard;
  std::vector<int> mine;
  for (int j = 0; j < run.grid_size; ++j) {
    if (shard.Owns(j)) mine.push_back(j);
  }
  for (size_t i = 0; i < mine.size(); ++i) {
    auto result = evaluator.Run(grid[mine[i]]);
    if (!result.ok()) return result.status();
    result->grid_index = mine[i];
    run.scenarios.push_back(*std::move(result));
    if (on_done) on_done(run.scenarios.back(), i + 1, mine.size());
  }
  run.kalman_gate = evaluator.kalman_calibration();
  return run;
}

}  // namespace tif::client
