// Per-scenario evaluation metrics for Prometheus: always exposed on the client's own metrics port
// while it runs, and pushed to a Pushgateway when one is given, grouped by scenario (job
// "tif_eval", grouping label scenario=<name>), each push replacing that group. Gauges, labelled
// {type, rate, process, detector, configuration, recovery, arm}:
//   tif_eval_formation_error_meters, tif_eval_steady_formation_error_meters,
//   tif_eval_min_separation_meters, tif_eval_collisions, tif_eval_improvement_ratio,
//   tif_eval_detection_f1 / _precision / _recall / _false_positive_rate (filtered arms only),
//   tif_eval_oracle_share; and tif_eval_scenarios_completed_total.
#ifndef TIF_CLIENT_METRICS_EXPORT_H_
#define TIF_CLIENT_METRICS_EXPORT_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/evaluation.h"
#include "prometheus/counter.h"
#include "prometheus/registry.h"

namespace prometheus {
class Exposer;
}

namespace tif::client {

class EvaluationExporter {
 public:
  // `metrics_address` "host:port" to expose on (empty: none; port 0 picks a free one);
  // `pushgateway` "host:port" (empty: no push). UNAVAILABLE when the address cannot be bound.
  static absl::StatusOr<std::unique_ptr<EvaluationExporter>> Create(
      const std::string& metrics_address, const std::string& pushgateway);
  ~EvaluationExporter();

  // Records (and pushes) one scenario's results. A failed push is returned but changes nothing
  // else: the run goes on and the exposition still has the values.
  absl::Status Publish(const ScenarioResult& result);

  // The bound metrics port (0 when not exposing).
  int port() const;
  // The text exposition of everything published so far (for tests).
  std::string Exposition() const;

 private:
  struct Families;
  explicit EvaluationExporter(std::string pushgateway);

  std::shared_ptr<prometheus::Registry> registry_;  // every scenario's metrics
  std::unique_ptr<Families> families_;
  prometheus::Counter* completed_ = nullptr;
  std::unique_ptr<prometheus::Exposer> exposer_;
  std::string pushgateway_;
};

// "offset-0.20-independent/lof/comprehensive/historical_average" -> a label-safe group name.
std::string ScenarioGroupName(const ScenarioSpec& spec);

}  // namespace tif::client

#endif  // TIF_CLIENT_METRICS_EXPORT_H_
