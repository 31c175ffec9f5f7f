#include "models/agent_filter.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "absl/functional/function_ref.h"
#include "absl/strings/str_cat.h"
#include "models/filter_engines.h"
#include "models/stored_format.h"

namespace tif {
namespace {

constexpr char kMagic[] = "TIFFLT";

int NumOthers(int num_senders, bool has_own) { return num_senders - 1 + (has_own ? 1 : 0); }

// Structural checks that need no fitted model. `where` (a prefix naming the frame in errors)
// is only built for an error: a big baseline has millions of frames, and composing a string
// for each took longer than the checks.
absl::Status ValidateFrameShape(const Frame& frame, const MessageSchema& schema,
                                absl::FunctionRef<std::string()> where) {
  if (frame.senders.size() != frame.messages.size()) {
    return absl::InvalidArgumentError(absl::StrCat(where(), "frame has ", frame.senders.size(),
                                                   " sender ids but ", frame.messages.size(),
                                                   " messages"));
  }
  if (frame.step < 0) {
    return absl::InvalidArgumentError(absl::StrCat(where(), "frame step is ", frame.step,
                                                   ", expected >= 0"));
  }
  // The checks ValidateMessage makes, without composing its error unless one fails.
  auto valid = [&](const Eigen::VectorXd& m) {
    return m.size() == schema.message_size && m.allFinite();
  };
  thread_local std::vector<int> sorted;
  sorted.assign(frame.senders.begin(), frame.senders.end());
  std::sort(sorted.begin(), sorted.end());
  for (size_t k = 1; k < sorted.size(); ++k) {
    if (sorted[k] == sorted[k - 1]) {
      return absl::InvalidArgumentError(
          absl::StrCat(where(), "sender ", sorted[k], " appears twice in the frame"));
    }
  }
  for (size_t k = 0; k < frame.senders.size(); ++k) {
    if (!valid(frame.messages[k])) {
      return ValidateMessage(schema, frame.messages[k],
                             absl::StrCat(where(), "message from sender ", frame.senders[k]));
    }
  }
  if (frame.own.size() > 0 && !valid(frame.own)) {
    return ValidateMessage(schema, frame.own, absl::StrCat(where(), "own state"));
  }
  return absl::OkStatus();
}

}  // namespace

std::string TemporalReferenceName(TemporalReference r) {
  return r == TemporalReference::kLastTrusted ? "last_trusted" : "last_received";
}

FilterSpec WithFamilyDefaults(FilterSpec spec) {
  if (spec.resync_after == kResyncAfterFamilyDefault) {
    spec.resync_after = spec.detector.kind == DetectorKind::kDynamics
                            ? defaults::kDynamicsResyncAfter
                            : defaults::kFeatureResyncAfter;
  }
  return spec;
}

absl::StatusOr<TemporalReference> TemporalReferenceByName(const std::string& name) {
  if (name == "last_trusted") return TemporalReference::kLastTrusted;
  if (name == "last_received") return TemporalReference::kLastReceived;
  return absl::InvalidArgumentError(absl::StrCat("unknown temporal reference '", name,
                                                 "', expected last_trusted or last_received"));
}

Eigen::MatrixXd FeatureTracker::Extract(const Frame& frame) const {
  return Extract(frame, frame.messages);
}

Eigen::MatrixXd FeatureTracker::Extract(const Frame& frame,
                                        const std::vector<Eigen::VectorXd>& as_other) const {
  const int n = static_cast<int>(frame.messages.size());
  Eigen::MatrixXd rows(n, extractor_->dimension());
  Eigen::VectorXd out(extractor_->dimension());
  MessageContext context;
  context.heading = FrameHeading(extractor_->schema(), frame.own.size() > 0 ? &frame.own : nullptr,
                                 frame.messages);
  for (int k = 0; k < n; ++k) {
    context.message = &frame.messages[k];
    context.reference = nullptr;
    context.steps_since_reference = 1;
    const auto it = references_.find(frame.senders[k]);
    if (it != references_.end()) {
      context.reference = &it->second.message;
      context.steps_since_reference = std::max<int64_t>(1, frame.step - it->second.step);
    }
    context.others.clear();
    for (int j = 0; j < n; ++j) {
      if (j != k) context.others.push_back(&as_other[j]);
    }
    if (frame.own.size() > 0) context.others.push_back(&frame.own);
    extractor_->Extract(context, out);
    rows.row(k) = out.transpose();
  }
  return rows;
}

void FeatureTracker::Commit(const Frame& frame, const std::vector<bool>& becomes_reference) {
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    if (becomes_reference[k]) references_[frame.senders[k]] = {frame.messages[k], frame.step};
  }
}

namespace {

// Why `spec` cannot be fitted, before any frame is looked at.
absl::Status ValidateFitSpec(const FilterSpec& spec, bool dynamics) {
  if (dynamics && spec.configuration != kDynamicsConfiguration) {
    return absl::InvalidArgumentError(absl::StrCat("the dynamics detector uses no feature "
                                                   "configuration; got '", spec.configuration,
                                                   "', expected '", kDynamicsConfiguration, "'"));
  }
  if (spec.recovery == RecoveryMethod::kModel && !dynamics) {
    return absl::InvalidArgumentError(
        "recovery 'model' needs the dynamics detector (it recovers from the detector's state)");
  }
  if (auto s = ValidateSchema(spec.schema); !s.ok()) return s;
  if (!(spec.calibration_fraction >= 0 && spec.calibration_fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrCat("calibration_fraction is ",
                                                   spec.calibration_fraction,
                                                   ", expected [0, 1)"));
  }
  if (spec.history_window < 2 || spec.history_window > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("history_window is ", spec.history_window, ", expected 2..10000"));
  }
  if (spec.resync_after < 0 || spec.resync_after > 1000000) {
    return absl::InvalidArgumentError(
        absl::StrCat("resync_after is ", spec.resync_after, ", expected 0..1000000"));
  }
  if (spec.recovery == RecoveryMethod::kMotionModel && !spec.schema.has_kinematics()) {
    return absl::InvalidArgumentError(
        "motion_model recovery needs schema.position_offset and schema.velocity_offset");
  }
  return absl::OkStatus();
}

// What every frame fitted on must look like, taken from the baseline's first frame.
struct BaselineShape {
  // The first frame's sender count (feature detectors), or the most any frame had (dynamics).
  int num_senders = 0;
  bool has_own = false;
};

absl::StatusOr<BaselineShape> BaselineShapeOf(const std::vector<Episode>& baseline, bool dynamics) {
  const Frame* first = nullptr;
  int num_senders = 0;  // the most any frame had
  for (const Episode& e : baseline) {
    for (const Frame& frame : e) {
      if (first == nullptr) first = &frame;
      num_senders = std::max(num_senders, static_cast<int>(frame.senders.size()));
    }
  }
  if (first == nullptr) return absl::InvalidArgumentError("baseline is empty: no frames to fit on");
  if (num_senders == 0) return absl::InvalidArgumentError("baseline frames hold no messages");
  if (!dynamics) num_senders = static_cast<int>(first->senders.size());
  if (num_senders == 0) return absl::InvalidArgumentError("the first baseline frame is empty");
  return BaselineShape{num_senders, first->own.size() > 0};
}

// Every frame of `episodes` ("baseline" or "calibration", for errors) must have `shape`.
absl::Status ValidateEpisodes(const std::vector<Episode>& episodes, const char* what,
                              const BaselineShape& shape, const FilterSpec& spec, bool dynamics) {
  for (size_t e = 0; e < episodes.size(); ++e) {
    for (size_t t = 0; t < episodes[e].size(); ++t) {
      const Frame& frame = episodes[e][t];
      auto where = [&] { return absl::StrCat(what, " episode ", e, " frame ", t, ": "); };
      if (dynamics && frame.senders.empty()) continue;
      if (auto s = ValidateFrameShape(frame, spec.schema, where); !s.ok()) return s;
      // The dynamics detector learns from whatever arrived (a lossy baseline has gaps); the
      // feature detectors' fixed-width inter-agent features need every sender at fit time.
      const int senders = static_cast<int>(frame.senders.size());
      const bool count_ok = dynamics ? senders <= shape.num_senders : senders == shape.num_senders;
      if (!count_ok || (frame.own.size() > 0) != shape.has_own) {
        return absl::InvalidArgumentError(absl::StrCat(
            where(), "has ", frame.senders.size(), " senders",
            frame.own.size() > 0 ? " and" : " and no", " own state; the first frame had ",
            shape.num_senders, shape.has_own ? " and" : " and no", " own state"));
      }
      if (t > 0 && frame.step <= episodes[e][t - 1].step) {
        return absl::InvalidArgumentError(absl::StrCat(
            where(), "step ", frame.step, " does not follow step ", episodes[e][t - 1].step));
      }
    }
  }
  return absl::OkStatus();
}

// Without calibration episodes, episodes at the end of the baseline are held out for the
// threshold: how many.
int HeldOutEpisodes(int episodes, bool has_calibration, double calibration_fraction) {
  if (has_calibration || !(calibration_fraction > 0) || episodes < 2) return 0;
  return std::clamp(static_cast<int>(std::lround(episodes * calibration_fraction)), 1,
                    episodes - 1);
}

// The feature rows of every message, every message trusted: those fitted on, and those that set
// the threshold (the held-out baseline episodes, then the calibration episodes).
struct FeatureRows {
  Eigen::MatrixXd fit;
  Eigen::MatrixXd held;
};

FeatureRows ExtractFeatureRows(const FeatureExtractor& extractor,
                               const std::vector<Episode>& baseline,
                               const std::vector<Episode>& calibration, int held_out) {
  const int episodes = static_cast<int>(baseline.size());
  std::vector<Eigen::MatrixXd> blocks[2];  // [0] fit, [1] calibration
  int64_t rows[2] = {0, 0};
  FeatureTracker tracker(&extractor);
  const int total = episodes + static_cast<int>(calibration.size());
  for (int e = 0; e < total; ++e) {
    tracker.Reset();
    const Episode& episode = e < episodes ? baseline[e] : calibration[e - episodes];
    const int part = e >= episodes - held_out ? 1 : 0;
    for (size_t t = 0; t < episode.size(); ++t) {
      const Frame& frame = episode[t];
      blocks[part].push_back(tracker.Extract(frame));
      rows[part] += blocks[part].back().rows();
      tracker.Commit(frame, std::vector<bool>(frame.messages.size(), true));
    }
  }
  FeatureRows out{Eigen::MatrixXd(rows[0], extractor.dimension()),
                  Eigen::MatrixXd(rows[1], extractor.dimension())};
  for (int part = 0; part < 2; ++part) {
    Eigen::MatrixXd& target = part == 0 ? out.fit : out.held;
    int64_t at = 0;
    for (const auto& b : blocks[part]) {
      target.middleRows(at, b.rows()) = b;
      at += b.rows();
    }
  }
  return out;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const FilterModel>> FilterModel::Fit(
    const std::vector<Episode>& baseline, const FilterSpec& requested,
    const std::vector<Episode>& calibration) {
  const FilterSpec spec = WithFamilyDefaults(requested);
  const bool dynamics = spec.detector.kind == DetectorKind::kDynamics;
  absl::StatusOr<FeatureConfiguration> configuration =
      dynamics
          ? absl::StatusOr<FeatureConfiguration>(FeatureConfiguration{kDynamicsConfiguration, 0})
          : ConfigurationByName(spec.configuration);
  if (!configuration.ok()) return configuration.status();
  if (auto s = ValidateFitSpec(spec, dynamics); !s.ok()) return s;
  auto shape = BaselineShapeOf(baseline, dynamics);
  if (!shape.ok()) return shape.status();
  if (auto s = ValidateEpisodes(baseline, "baseline", *shape, spec, dynamics); !s.ok()) return s;
  if (auto s = ValidateEpisodes(calibration, "calibration", *shape, spec, dynamics); !s.ok()) {
    return s;
  }
  const int held_out = HeldOutEpisodes(static_cast<int>(baseline.size()), !calibration.empty(),
                                       spec.calibration_fraction);
  auto family = dynamics ? FitDynamics(baseline, held_out, calibration, spec, shape->has_own)
                         : FitFeatures(baseline, held_out, calibration, spec, *configuration,
                                       shape->num_senders, shape->has_own);
  if (!family.ok()) return family.status();
  return std::shared_ptr<const FilterModel>(
      new FilterModel(spec, shape->num_senders, shape->has_own, *std::move(family)));
}

absl::StatusOr<std::shared_ptr<const FittedFamily>> FilterModel::FitFeatures(
    const std::vector<Episode>& baseline, int held_out, const std::vector<Episode>& calibration,
    const FilterSpec& spec, const FeatureConfiguration& configuration, int num_senders,
    bool has_own) {
  auto extractor =
      FeatureExtractor::Create(configuration, spec.schema, NumOthers(num_senders, has_own));
  if (!extractor.ok()) return extractor.status();
  const FeatureRows rows = ExtractFeatureRows(*extractor, baseline, calibration, held_out);
  auto trust = TrustModel::Fit(rows.fit, rows.held, spec.detector);
  if (!trust.ok()) {
    const int episodes = static_cast<int>(baseline.size());
    return absl::Status(
        trust.status().code(),
        absl::StrCat("fitting on ", rows.fit.rows(), " baseline vectors from ", episodes - held_out,
                     " of ", episodes, " episodes: ", trust.status().message()));
  }
  return FeatureFamily(*std::move(extractor), *std::move(trust));
}

namespace {

// Each sender's messages in one episode as one link sequence (with the receiver's own state);
// `flight` numbers the episode.
void AppendLinks(const Episode& episode, int flight, std::vector<LinkSequence>& out) {
  if (episode.empty()) return;
  const size_t first = out.size();
  std::map<int, size_t> index;
  const auto start = [&](int sender) {
    LinkSequence& s = out.emplace_back();
    s.sender = sender;
    s.flight = flight;
  };
  for (size_t k = 0; k < episode.front().senders.size(); ++k) {
    start(episode.front().senders[k]);
    index[episode.front().senders[k]] = first + k;
  }
  for (const Frame& frame : episode) {
    for (size_t k = 0; k < frame.senders.size(); ++k) {
      auto it = index.find(frame.senders[k]);
      if (it == index.end()) {  // a sender that joined later gets a sequence of its own
        it = index.emplace(frame.senders[k], out.size()).first;
        start(frame.senders[k]);
      }
      LinkSequence& s = out[it->second];
      s.steps.push_back(frame.step);
      s.messages.push_back(frame.messages[k]);
      s.own.push_back(&frame.own);
    }
  }
}

// The receiver's own states of one episode: they obey the same physics as its peers' messages.
LinkSequence OwnSequence(const Episode& episode) {
  LinkSequence s;
  for (const Frame& frame : episode) {
    s.steps.push_back(frame.step);
    s.messages.push_back(frame.own);
  }
  return s;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const FittedFamily>> FilterModel::FitDynamics(
    const std::vector<Episode>& baseline, int held_out, const std::vector<Episode>& calibration,
    const FilterSpec& spec, bool has_own) {
  std::vector<LinkSequence> fit, held;
  const int episodes = static_cast<int>(baseline.size());
  for (int e = 0; e < episodes; ++e) {
    const bool is_held = e >= episodes - held_out;
    AppendLinks(baseline[e], e, is_held ? held : fit);
    if (!is_held && has_own) fit.push_back(OwnSequence(baseline[e]));
  }
  for (size_t c = 0; c < calibration.size(); ++c) {
    AppendLinks(calibration[c], episodes + static_cast<int>(c), held);
  }
  DynamicsOptions options;
  options.false_alarm_budget = spec.detector.false_alarm_budget;
  options.max_condition_scale = spec.detector.max_condition_scale;
  options.placement_share = spec.detector.placement_share;
  options.resync_after = spec.resync_after;
  auto dynamics = DynamicsModel::Fit(fit, held, spec.schema, options);
  if (!dynamics.ok()) return dynamics.status();
  return DynamicsFamily(*std::move(dynamics));
}

const DynamicsModel* FilterModel::dynamics() const { return family_->models().dynamics.get(); }

const std::shared_ptr<const DynamicsModel>& FilterModel::shared_dynamics() const {
  return family_->models().dynamics;
}

const TrustModel& FilterModel::trust_model() const { return *family_->models().trust; }

int FilterModel::feature_dimension() const { return family_->input_dimension(); }

double FilterModel::threshold() const { return family_->threshold(); }

int64_t FilterModel::fit_vectors() const { return family_->fit_vectors(); }

int64_t FilterModel::calibration_vectors() const { return family_->calibration_vectors(); }

size_t FilterModel::MemoryBytes() const { return sizeof(*this) + family_->MemoryBytes(); }

absl::Status FilterModel::ValidateFrame(const Frame& frame) const {
  if (auto s = ValidateFrameShape(frame, spec_.schema, [] { return std::string(); }); !s.ok()) {
    return s;
  }
  if (auto s = family_->CheckSenderCount(static_cast<int>(frame.senders.size()), num_senders_);
      !s.ok()) {
    return s;
  }
  if ((frame.own.size() > 0) != has_own_) {
    return absl::InvalidArgumentError(has_own_
                                          ? "frame has no own state, the detector was fitted with it"
                                          : "frame has an own state, the detector was fitted without");
  }
  return absl::OkStatus();
}

struct FilterModel::Stored {
  FilterSpec spec;
  int num_senders = 0;
  bool has_own = false;
  bool uses_dynamics = false;  // the detector family; version 1 had feature detectors only
  FamilyModels family;
};

namespace {
constexpr SealedFormat kFilterFile{kMagic, "filter model", FilterModel::kFormatVersion, 1};
}  // namespace

template <typename Fields, typename Self>
void FilterModel::StoredFields(Fields& f, Self& self) {
  f.Field("configuration", self.spec.configuration);
  f.Part("schema", self.spec.schema);
  f.Field("calibration fraction", self.spec.calibration_fraction);
  f.Field("temporal reference", self.spec.temporal_reference, TemporalReference::kLastReceived);
  f.Field("recovery", self.spec.recovery, RecoveryMethod::kModel);
  f.Field("history window", self.spec.history_window);
  f.Field("resync after", self.spec.resync_after);
  f.Field("senders", self.num_senders);
  f.Field("own state", self.has_own);
  if (f.version() >= 2) f.Field("detector family", self.uses_dynamics);
  if (self.uses_dynamics) {
    f.Part("dynamics detector", self.family.dynamics);
  } else {
    f.Part("feature detector", self.family.trust);
  }
}

std::string FilterModel::ToBytes() const {
  const FamilyModels& family = family_->models();
  const Stored stored{spec_, num_senders_, has_own_, family.dynamics != nullptr, family};
  return Seal(kFilterFile, [&stored](FieldWriter& f) { StoredFields(f, stored); });
}

absl::StatusOr<std::shared_ptr<const FilterModel>> FilterModel::FromStored(Stored s,
                                                                           ByteReader& r) {
  FilterSpec& spec = s.spec;
  if (spec.history_window < 2 || spec.resync_after < 0 || spec.resync_after > 1000000 ||
      s.num_senders < 1 ||
      s.num_senders > 4096) {
    return r.Error("filter spec fields are out of range");
  }
  if (s.uses_dynamics) {
    const DynamicsModel& dynamics = *s.family.dynamics;
    if (spec.configuration != kDynamicsConfiguration ||
        !(dynamics.schema().message_size == spec.schema.message_size)) {
      return r.Error("dynamics detector does not match its filter spec");
    }
    spec.detector.kind = DetectorKind::kDynamics;
    spec.detector.false_alarm_budget = dynamics.options().false_alarm_budget;
    spec.detector.max_condition_scale = dynamics.options().max_condition_scale;
    spec.detector.placement_share = dynamics.options().placement_share;
    return std::shared_ptr<const FilterModel>(new FilterModel(
        spec, s.num_senders, s.has_own, DynamicsFamily(std::move(s.family.dynamics))));
  }
  if (spec.recovery == RecoveryMethod::kModel) {
    return r.Error("recovery 'model' without the dynamics detector");
  }
  const TrustModel& trust = *s.family.trust;
  spec.detector = trust.spec();
  auto cfg = ConfigurationByName(spec.configuration);
  if (!cfg.ok()) return r.Error(cfg.status().message());
  auto extractor = FeatureExtractor::Create(*cfg, spec.schema, NumOthers(s.num_senders, s.has_own));
  if (!extractor.ok()) return r.Error(extractor.status().message());
  if (extractor->dimension() != trust.dimension()) {
    return r.Error(absl::StrCat("features have ", extractor->dimension(),
                                " dimensions, the detector ", trust.dimension()));
  }
  return std::shared_ptr<const FilterModel>(
      new FilterModel(spec, s.num_senders, s.has_own,
                      FeatureFamily(*std::move(extractor), std::move(s.family.trust))));
}

absl::StatusOr<std::shared_ptr<const FilterModel>> FilterModel::FromBytes(absl::string_view bytes) {
  std::shared_ptr<const FilterModel> model;
  auto status = Unseal(kFilterFile, bytes, [&model](FieldReader& f) -> absl::Status {
    Stored stored;
    StoredFields(f, stored);
    if (!f.ok()) return f.status();
    auto built = FromStored(std::move(stored), f.bytes());
    if (!built.ok()) return built.status();
    model = *std::move(built);
    return absl::OkStatus();
  });
  if (!status.ok()) return status;
  return model;
}

AgentFilter::AgentFilter(std::shared_ptr<const FilterModel> model) { set_model(std::move(model)); }
AgentFilter::~AgentFilter() = default;
AgentFilter::AgentFilter(AgentFilter&&) noexcept = default;
AgentFilter& AgentFilter::operator=(AgentFilter&&) noexcept = default;

void AgentFilter::set_model(std::shared_ptr<const FilterModel> model) {
  model_ = std::move(model);
  recovery_ = model_->spec().recovery;
  engine_ = model_->family().NewEngine(*model_);
  Reset();
}

void AgentFilter::Reset() {
  engine_->Reset();
  histories_.clear();
  last_heard_.clear();
  last_step_ = -1;
  started_ = false;
}

FilterContext AgentFilter::Context() const {
  return FilterContext{*model_, recovery_, histories_, last_heard_};
}

absl::Status AgentFilter::CheckFrame(const Frame& frame) const {
  if (auto s = model_->ValidateFrame(frame); !s.ok()) return s;
  if (started_ && frame.step <= last_step_) {
    return absl::FailedPreconditionError(
        absl::StrCat("step ", frame.step, " is not after the last filtered step ", last_step_,
                     "; reset the agent at an episode boundary"));
  }
  return absl::OkStatus();
}

absl::StatusOr<FrameVerdict> AgentFilter::Evaluate(
    const Frame& frame, std::vector<TrackAssessment>* assessments) const {
  if (auto s = CheckFrame(frame); !s.ok()) return s;
  FrameVerdict verdict;
  verdict.step = frame.step;
  engine_->Evaluate(frame, Context(), verdict, assessments);
  PredictAbsent(frame, verdict);
  return verdict;
}

void AgentFilter::PredictAbsent(const Frame& frame, FrameVerdict& verdict) const {
  const FilterContext context = Context();
  for (const int sender : context.AbsentSenders(frame)) {
    MessageVerdict v;
    v.sender = sender;
    v.score = 0;
    v.trust = 0;
    v.trusted = false;
    v.missing = true;
    if (auto predicted = engine_->PredictAbsent(sender, frame, context)) {
      v.output = *std::move(predicted);
      v.recovered = true;
    } else {
      context.RecoverFromHistory(frame.step, v);
    }
    verdict.absent.push_back(std::move(v));
  }
}

absl::StatusOr<FrameVerdict> AgentFilter::Score(const Frame& frame) const {
  return Evaluate(frame, nullptr);
}

absl::StatusOr<FrameVerdict> AgentFilter::Filter(const Frame& frame) {
  std::vector<TrackAssessment> assessments;
  auto verdict = Evaluate(frame, &assessments);
  if (!verdict.ok()) return verdict.status();
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    const MessageVerdict& v = verdict->messages[k];
    if (v.trusted) {
      auto [it, inserted] = histories_.try_emplace(v.sender, model_->spec().history_window);
      it->second.AddTrusted(frame.step, frame.messages[k]);
    }
    last_heard_[v.sender] = frame.step;
  }
  engine_->Commit(frame, *verdict, assessments);
  last_step_ = frame.step;
  started_ = true;
  return verdict;
}

}  // namespace tif
