// Runs the scenarios of one shard of a grid through an evaluator, in grid order, reporting each
// result as it lands (progress, metrics export). The whole grid is shard 0/1.
#ifndef TIF_CLIENT_RUN_H_
#define TIF_CLIENT_RUN_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/evaluation.h"
#include "client/grid.h"
#include "client/results_io.h"

namespace tif::client {

// Called after each scenario: the result, its position in this shard and the shard's size.
using ScenarioDone = std::function<void(const ScenarioResult&, size_t done, size_t total)>;

absl::StatusOr<EvaluationResults> RunGrid(Evaluator& evaluator,
                                          const std::vector<ScenarioSpec>& grid, Shard shard,
                                          const std::string& command_line,
                                          const ScenarioDone& on_done = nullptr);

}  // namespace tif::client

#endif  // TIF_CLIENT_RUN_H_
