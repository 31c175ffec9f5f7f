#include "client/metrics_export.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "prometheus/exposer.h"
#include "prometheus/gateway.h"
#include "prometheus/gauge.h"
#include "prometheus/text_serializer.h"

namespace tif::client {

std::string ScenarioGroupName(const ScenarioSpec& spec) {
  return absl::StrReplaceAll(spec.Name(), {{"/", "__"}});
}

// Every gauge family of the exposition, registered once on one registry: families are
// per name, scenarios are label sets within them (two registries with the same families would
// repeat their HELP and TYPE lines, which the text format forbids).
struct EvaluationExporter::Families {
  explicit Families(prometheus::Registry& registry) {
    auto gauge = [&](const std::string& name, const std::string& help) {
      return &prometheus::BuildGauge().Name(name).Help(help).Register(registry);
    };
    error = gauge("tif_eval_formation_error_meters", "Mean formation error of an arm.");
    steady = gauge("tif_eval_steady_formation_error_meters",
                   "Formation error over the last 50 steps of an arm.");
    separation = gauge("tif_eval_min_separation_meters",
                       "Smallest distance between two drones over an arm's episodes.");
    collisions = gauge("tif_eval_collisions", "Pair contacts closer than 0.3 m in an arm.");
    improvement = gauge("tif_eval_improvement_ratio",
                        "Reduction of the mean formation error relative to no filter.");
    f1 = gauge("tif_eval_detection_f1", "Detection F1 against ground truth.");
    precision = gauge("tif_eval_detection_precision", "Detection precision.");
    recall = gauge("tif_eval_detection_recall", "Detection recall.");
    fpr = gauge("tif_eval_detection_false_positive_rate",
                "Share of clean messages judged untrusted.");
    share = gauge("tif_eval_oracle_share",
                  "Share of the oracle's improvement over no filter that TIF captures.");
  }

  // Sets one scenario's label sets (a scenario run again overwrites its own values).
  void Record(const ScenarioResult& r) {
    const prometheus::Labels base = {
        {"type", sim::CompromiseTypeName(r.spec.compromise.type)},
        {"rate", absl::StrFormat("%.2f", r.spec.compromise.rate)},
        {"process", sim::CompromiseProcessName(r.spec.compromise.process) +
                        (r.spec.compromise.faulty_agent ? "_faulty_agent" : "")},
        {"detector", r.spec.detector},
        {"configuration", r.spec.configuration},
        {"recovery", RecoveryMethodName(r.spec.recovery)}};
    for (const ArmResult& a : r.arms) {
      prometheus::Labels labels = base;
      labels["arm"] = a.arm;
      error->Add(labels).Set(a.mean_formation_error);
      steady->Add(labels).Set(a.steady_formation_error);
      separation->Add(labels).Set(a.min_separation);
      collisions->Add(labels).Set(a.collisions);
      improvement->Add(labels).Set(r.ImprovementPercent(a.arm) / 100.0);
      if (a.has_detection) {
        f1->Add(labels).Set(a.detection.f1());
        precision->Add(labels).Set(a.detection.precision());
        recall->Add(labels).Set(a.detection.recall());
        fpr->Add(labels).Set(a.detection.false_positive_rate());
      }
    }
    share->Add(base).Set(r.OracleShare());
  }

  prometheus::Family<prometheus::Gauge>*error, *steady, *separation, *collisions, *improvement,
      *f1, *precision, *recall, *fpr, *share;
};

EvaluationExporter::EvaluationExporter(std::string pushgateway)
    : registry_(std::make_shared<prometheus::Registry>()),
      families_(std::make_unique<Families>(*registry_)),
      pushgateway_(std::move(pushgateway)) {
  completed_ = &prometheus::BuildCounter()
                    .Name("tif_eval_scenarios_completed_total")
                    .Help("Evaluation scenarios completed by this client run.")
                    .Register(*registry_)
                    .Add({});
}

absl::StatusOr<std::unique_ptr<EvaluationExporter>> EvaluationExporter::Create(
    const std::string& metrics_address, const std::string& pushgateway) {
  std::unique_ptr<EvaluationExporter> exporter(new EvaluationExporter(pushgateway));
  if (!metrics_address.empty()) {
    try {  // civetweb reports a busy port by throwing; no exception leaves this function
      exporter->exposer_ = std::make_unique<prometheus::Exposer>(metrics_address);
    } catch (const std::exception& e) {
      return absl::UnavailableError(absl::StrCat("cannot expose metrics on ", metrics_address,
                                                 ": ", e.what()));
    }
    exporter->exposer_->RegisterCollectable(exporter->registry_);
  }
  return exporter;
}

EvaluationExporter::~EvaluationExporter() = default;

int EvaluationExporter::port() const {
  return exposer_ ? exposer_->GetListeningPorts().front() : 0;
}

absl::Status EvaluationExporter::Publish(const ScenarioResult& r) {
  families_->Record(r);
  completed_->Increment();
  if (pushgateway_.empty()) return absl::OkStatus();
  std::vector<std::string> hostport = absl::StrSplit(pushgateway_, absl::MaxSplits(':', 1));
  if (hostport.size() != 2) {
    return absl::InvalidArgumentError("--pushgateway must be host:port, got " + pushgateway_);
  }
  // The push carries this scenario only: its own registry, pushed as its own group.
  auto registry = std::make_shared<prometheus::Registry>();
  Families(*registry).Record(r);
  prometheus::Gateway gateway(hostport[0], hostport[1], "tif_eval",
                              {{"scenario", ScenarioGroupName(r.spec)}});
  gateway.RegisterCollectable(registry);
  const int code = gateway.Push();  // PUT: replaces the scenario's group
  if (code < 200 || code >= 300) {
    return absl::UnavailableError(absl::StrFormat("Pushgateway %s answered %d for scenario %s",
                                                  pushgateway_, code, r.spec.Name()));
  }
  return absl::OkStatus();
}

std::string EvaluationExporter::Exposition() const {
  return prometheus::TextSerializer().Serialize(registry_->Collect());
}

}  // namespace tif::client
