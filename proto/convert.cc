#include "proto/convert.h"

#include "absl/strings/str_cat.h"
#include "models/detector_defaults.h"
#include "proto/rpc_status.h"

namespace tif::convert {
namespace {

// The engine's refusal of a spec field, as the contract's: the field's path in the message and
// a BadRequest naming it.
absl::Status WithContext(const absl::Status& s, const std::string& field) {
  if (s.ok()) return s;
  absl::Status out = rpc::WithContext(s, field);
  if (out.code() != absl::StatusCode::kInvalidArgument) return out;
  return rpc::WithFieldViolation(out, field, s.message());
}

}  // namespace

absl::StatusOr<FilterSpec> SpecFromProto(const tif::v1::DetectorSpec& p) {
  FilterSpec spec;
  auto kind = DetectorKindByName(p.kind().empty() ? defaults::kServiceDetectorKind : p.kind());
  if (!kind.ok()) return WithContext(kind.status(), "spec.kind");
  spec.detector.kind = *kind;
  const bool dynamics = *kind == DetectorKind::kDynamics;
  if (dynamics) {
    if (!p.feature_configuration().empty() &&
        p.feature_configuration() != kDynamicsConfiguration) {
      return rpc::InvalidField("spec.feature_configuration", absl::StrCat(
          "spec.feature_configuration: the dynamics detector uses none; got '",
          p.feature_configuration(), "', expected empty or '", kDynamicsConfiguration, "'"));
    }
    spec.configuration = kDynamicsConfiguration;
  } else {
    spec.configuration = p.feature_configuration().empty() ? defaults::kFeatureConfiguration
                                                           : p.feature_configuration();
    if (auto c = ConfigurationByName(spec.configuration); !c.ok()) {
      return WithContext(c.status(), "spec.feature_configuration");
    }
  }
  spec.detector.contamination =
      p.contamination() == 0 ? defaults::kContamination : p.contamination();
  spec.detector.false_alarm_budget =
      p.has_false_alarm_budget() ? p.false_alarm_budget() : defaults::kFalseAlarmBudget;
  if (!(spec.detector.false_alarm_budget > 0 && spec.detector.false_alarm_budget <= 0.5)) {
    return rpc::InvalidField("spec.false_alarm_budget", absl::StrCat("spec.false_alarm_budget is ",
                                                   spec.detector.false_alarm_budget,
                                                   ", expected (0, 0.5]"));
  }
  spec.detector.max_condition_scale =
      p.has_max_condition_scale() ? p.max_condition_scale() : defaults::kMaxConditionScale;
  if (!(spec.detector.max_condition_scale >= 1 && spec.detector.max_condition_scale <= 1e6)) {
    return rpc::InvalidField("spec.max_condition_scale",
                             absl::StrCat("spec.max_condition_scale is ",
                                          spec.detector.max_condition_scale,
                                          ", expected 1 (no adaptation) to 1e6"));
  }
  spec.detector.placement_share =
      p.has_placement_share() ? p.placement_share() : defaults::kPlacementShare;
  if (!(spec.detector.placement_share >= 0 && spec.detector.placement_share < 1)) {
    return rpc::InvalidField("spec.placement_share",
                             absl::StrCat("spec.placement_share is ",
                                          spec.detector.placement_share,
                                          ", expected 0 (no placement evidence) to below 1"));
  }
  spec.detector.n_neighbors = p.n_neighbors() == 0 ? defaults::kLofNeighbors : p.n_neighbors();
  spec.detector.seed = p.seed();
  spec.detector.sklearn_exact = p.sklearn_exact();
  // A service fit runs on one thread of the fit pool: the pool is its parallelism, so that
  // --fit_threads bounds the CPU that fits take.
  spec.detector.threads = 1;
  if (auto s = ValidateDetectorSpec(spec.detector); !s.ok()) return WithContext(s, "spec");
  if (!p.has_schema()) {
    return rpc::InvalidField("spec.schema", "spec.schema is required: message_size and the offsets");
  }
  const auto& ps = p.schema();
  spec.schema.message_size = ps.message_size();
  spec.schema.spatial_dims = ps.spatial_dims() == 0 ? defaults::kSpatialDims : ps.spatial_dims();
  spec.schema.position_offset = ps.has_position_offset() ? ps.position_offset() : -1;
  spec.schema.velocity_offset = ps.has_velocity_offset() ? ps.velocity_offset() : -1;
  spec.schema.dt = ps.dt() == 0 ? defaults::kDt : ps.dt();
  if (auto s = ValidateSchema(spec.schema); !s.ok()) return WithContext(s, "spec.schema");
  spec.calibration_fraction =
      p.has_calibration_fraction() ? p.calibration_fraction() : defaults::kCalibrationFraction;
  auto reference = TemporalReferenceByName(
      p.temporal_reference().empty() ? defaults::kTemporalReference : p.temporal_reference());
  if (!reference.ok()) return WithContext(reference.status(), "spec.temporal_reference");
  spec.temporal_reference = *reference;
  auto recovery = RecoveryMethodByName(
      !p.recovery().empty()
          ? p.recovery()
          : std::string(dynamics ? defaults::kDynamicsRecovery : defaults::kFeatureRecovery));
  if (!recovery.ok()) return WithContext(recovery.status(), "spec.recovery");
  if (*recovery == RecoveryMethod::kModel && !dynamics) {
    return rpc::InvalidField(
        "spec.recovery",
        "spec.recovery: 'model' needs kind 'dynamics' (it recovers from that detector's state)");
  }
  spec.recovery = *recovery;
  spec.history_window = p.history_window() == 0 ? defaults::kHistoryWindow : p.history_window();
  // A request asks for its family's value by leaving the field out; a negative one would read
  // as the library's "family default" (kResyncAfterFamilyDefault) and is refused instead.
  if (p.has_resync_after() && p.resync_after() < 0) {
    return rpc::InvalidField("spec.resync_after",
                             absl::StrCat("spec.resync_after is ", p.resync_after(),
                                          ", expected 0 (never) or more; leave it out for the "
                                          "detector's default"));
  }
  spec.resync_after = p.has_resync_after() ? p.resync_after() : kResyncAfterFamilyDefault;
  return WithFamilyDefaults(std::move(spec));
}

tif::v1::DetectorSpec SpecToProto(const FilterSpec& spec) {
  tif::v1::DetectorSpec p;
  p.set_kind(DetectorKindName(spec.detector.kind));
  p.set_feature_configuration(spec.configuration);
  p.set_contamination(spec.detector.contamination);
  p.set_false_alarm_budget(spec.detector.false_alarm_budget);
  if (spec.detector.kind == DetectorKind::kDynamics) {
    p.set_max_condition_scale(spec.detector.max_condition_scale);
    p.set_placement_share(spec.detector.placement_share);
  }
  p.set_n_neighbors(spec.detector.n_neighbors);
  p.set_seed(spec.detector.seed);
  p.set_sklearn_exact(spec.detector.sklearn_exact);
  auto* s = p.mutable_schema();
  s->set_message_size(spec.schema.message_size);
  s->set_spatial_dims(spec.schema.spatial_dims);
  if (spec.schema.has_position()) s->set_position_offset(spec.schema.position_offset);
  if (spec.schema.has_velocity()) s->set_velocity_offset(spec.schema.velocity_offset);
  s->set_dt(spec.schema.dt);
  p.set_calibration_fraction(spec.calibration_fraction);
  p.set_temporal_reference(TemporalReferenceName(spec.temporal_reference));
  p.set_recovery(RecoveryMethodName(spec.recovery));
  p.set_history_window(spec.history_window);
  p.set_resync_after(spec.resync_after);
  return p;
}

Frame FrameFromProto(const tif::v1::Frame& p) {
  Frame f;
  f.step = p.step();
  f.own = Eigen::Map<const Eigen::VectorXd>(p.own().data(), p.own_size());
  f.senders.reserve(p.messages_size());
  f.messages.reserve(p.messages_size());
  for (const auto& m : p.messages()) {
    f.senders.push_back(m.sender());
    f.messages.push_back(Eigen::Map<const Eigen::VectorXd>(m.values().data(), m.values_size()));
  }
  return f;
}

tif::v1::Frame FrameToProto(const Frame& f) {
  tif::v1::Frame p;
  p.set_step(f.step);
  p.mutable_own()->Add(f.own.data(), f.own.data() + f.own.size());
  for (size_t k = 0; k < f.messages.size(); ++k) {
    auto* m = p.add_messages();
    m->set_sender(f.senders[k]);
    m->mutable_values()->Add(f.messages[k].data(), f.messages[k].data() + f.messages[k].size());
  }
  return p;
}

}  // namespace tif::convert
