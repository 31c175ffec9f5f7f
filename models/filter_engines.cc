#include "models/filter_engines.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "models/features.h"
#include "models/residual_window.h"
#include "models/trust_model.h"

namespace tif {

std::optional<Eigen::VectorXd> FilterContext::Recover(int sender, int64_t step) const {
  const auto it = histories.find(sender);
  if (it == histories.end()) return std::nullopt;
  // The dynamics detector knows which fields wrap around; the feature detectors take every
  // field as a plain number.
  const DynamicsModel* dynamics = model.dynamics();
  return it->second.Recover(recovery, step, model.spec().schema,
                            dynamics != nullptr ? &dynamics->periodic() : nullptr);
}

void FilterContext::RecoverFromHistory(int64_t step, MessageVerdict& v) const {
  if (auto recovered = Recover(v.sender, step)) {
    v.output = *std::move(recovered);
    v.recovered = true;
    return;
  }
  v.output.resize(0);
  v.withheld = true;
}

std::vector<int> FilterContext::AbsentSenders(const Frame& frame) const {
  std::vector<int> absent;
  for (const auto& [sender, step] : last_heard) {
    if (frame.step - step > kMaxAbsentSteps) continue;
    if (std::find(frame.senders.begin(), frame.senders.end(), sender) == frame.senders.end()) {
      absent.push_back(sender);
    }
  }
  return absent;
}

namespace {

// The paper's detectors: features of each message against its sender's temporal reference and
// the other messages of the step, scored by the fitted TrustModel (agent_filter.h).
class FeatureEngine final : public FilterEngine {
 public:
  FeatureEngine(const FilterModel& model, const FeatureExtractor& extractor,
                const TrustModel& trust)
      : model_(model), extractor_(extractor), trust_(trust), tracker_(&extractor) {}

  void Evaluate(const Frame& frame, const FilterContext& context, FrameVerdict& verdict,
                std::vector<TrackAssessment>* assessments) const override;
  std::optional<Eigen::VectorXd> PredictAbsent(int, const Frame&,
                                               const FilterContext&) const override {
    return std::nullopt;  // the history recovers an absent sender
  }
  void Commit(const Frame& frame, const FrameVerdict& verdict,
              const std::vector<TrackAssessment>& assessments) override;
  void Reset() override {
    tracker_.Reset();
    untrusted_run_.clear();
  }

 private:
  // Each message's decision, with the consensus pass when the first flags any (agent_filter.h).
  std::vector<TrustDecision> Decide(const Frame& frame, const Frame& full,
                                    const FilterContext& context) const;
  // The frame as the feature extractor needs it: every fitted sender present, a missing one as
  // its recovered message, or (nothing to recover from) the mean of the messages present.
  // The frame's own messages come first, in their order.
  Frame CompleteForFeatures(const Frame& frame, const FilterContext& context) const;

  const FilterModel& model_;
  const FeatureExtractor& extractor_;
  const TrustModel& trust_;
  FeatureTracker tracker_;
  std::map<int, int> untrusted_run_;  // consecutive untrusted messages per sender
};

std::vector<TrustDecision> FeatureEngine::Decide(const Frame& frame, const Frame& full,
                                                 const FilterContext& context) const {
  const size_t n = frame.messages.size();
  Eigen::MatrixXd features = tracker_.Extract(full);
  std::vector<TrustDecision> decisions(n);
  Eigen::VectorXd row(features.cols());
  auto decide_all = [&] {
    bool any_flagged = false;
    for (size_t k = 0; k < n; ++k) {
      row = features.row(static_cast<Eigen::Index>(k)).transpose();
      decisions[k] = trust_.Decide(row);
      any_flagged |= !decisions[k].trusted;
    }
    return any_flagged;
  };
  const uint32_t groups = extractor_.configuration().groups;
  if (decide_all() && (groups & (kInterAgent | kFormation)) && n > 1) {
    // Consensus pass: flagged messages appear to the others as their recovered values.
    std::vector<Eigen::VectorXd> as_other = full.messages;
    for (size_t k = 0; k < n; ++k) {
      if (decisions[k].trusted) continue;
      if (auto recovered = context.Recover(frame.senders[k], frame.step)) {
        as_other[k] = *std::move(recovered);
      }
    }
    // A second look can only clear a message: one flagged because another corrupted message
    // distorted its comparisons is trusted when that one no longer counts; a message trusted
    // in the first pass stays trusted. Each keeps its better-scoring decision.
    const std::vector<TrustDecision> first = decisions;
    features = tracker_.Extract(full, as_other);
    decide_all();
    for (size_t k = 0; k < n; ++k) {
      if (first[k].score > decisions[k].score) decisions[k] = first[k];
    }
  }
  return decisions;
}

void FeatureEngine::Evaluate(const Frame& frame, const FilterContext& context,
                             FrameVerdict& verdict, std::vector<TrackAssessment>*) const {
  const size_t n = frame.messages.size();
  // Fixed-width features need every fitted sender: missing ones stand in as recovered.
  Frame completed;
  const bool partial = static_cast<int>(n) < model_.num_senders();
  if (partial) completed = CompleteForFeatures(frame, context);
  const std::vector<TrustDecision> decisions = Decide(frame, partial ? completed : frame, context);
  verdict.messages.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const TrustDecision& d = decisions[k];
    MessageVerdict& v = verdict.messages[k];
    v.sender = frame.senders[k];
    v.score = d.score;
    v.trust = d.trust;
    v.trusted = d.trusted;
    v.output = frame.messages[k];
    if (!d.trusted) context.RecoverFromHistory(frame.step, v);
  }
}

Frame FeatureEngine::CompleteForFeatures(const Frame& frame, const FilterContext& context) const {
  Frame full = frame;
  const MessageSchema& schema = model_.spec().schema;
  for (const int sender : context.AbsentSenders(frame)) {
    if (static_cast<int>(full.messages.size()) >= model_.num_senders()) break;
    if (auto recovered = context.Recover(sender, frame.step)) {
      full.senders.push_back(sender);
      full.messages.push_back(*std::move(recovered));
    }
  }
  // Nothing known of the rest: the mean of what is there (or the receiver's own state) is the
  // value that least distorts the others' inter-agent features. Negative ids: no reference.
  Eigen::VectorXd fill = frame.own.size() > 0 ? frame.own : Eigen::VectorXd();
  if (!frame.messages.empty()) {
    fill = Eigen::VectorXd::Zero(schema.message_size);
    for (const auto& m : frame.messages) fill += m;
    fill /= static_cast<double>(frame.messages.size());
  }
  if (fill.size() == 0) fill = Eigen::VectorXd::Zero(schema.message_size);
  for (int id = -1; static_cast<int>(full.messages.size()) < model_.num_senders(); --id) {
    full.senders.push_back(id);
    full.messages.push_back(fill);
  }
  return full;
}

void FeatureEngine::Commit(const Frame& frame, const FrameVerdict& verdict,
                           const std::vector<TrackAssessment>&) {
  const bool last_received = model_.spec().temporal_reference == TemporalReference::kLastReceived;
  std::vector<bool> becomes_reference(frame.messages.size());
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    const MessageVerdict& v = verdict.messages[k];
    int& run = untrusted_run_[v.sender];
    run = v.trusted ? 0 : run + 1;
    const int resync = model_.spec().resync_after;
    const bool resynchronise = resync > 0 && run >= resync;
    if (resynchronise) run = 0;
    becomes_reference[k] = v.trusted || last_received || resynchronise;
  }
  tracker_.Commit(frame, becomes_reference);
}

// The dynamics detector: a track per sender judged by the learned one-step model, gates widened
// by the condition scale that the links' residual windows and the receiver's own track show
// (dynamics_model.h).
class DynamicsEngine final : public FilterEngine {
 public:
  explicit DynamicsEngine(const DynamicsModel& model) : model_(model) {}

  void Evaluate(const Frame& frame, const FilterContext& context, FrameVerdict& verdict,
                std::vector<TrackAssessment>* assessments) const override;
  std::optional<Eigen::VectorXd> PredictAbsent(int sender, const Frame& frame,
                                               const FilterContext& context) const override;
  void Commit(const Frame& frame, const FrameVerdict& verdict,
              const std::vector<TrackAssessment>& assessments) override;
  void Reset() override {
    tracks_.clear();
    windows_.clear();
    placement_windows_.clear();
    own_track_ = SenderTrack();
    own_window_.Clear();
  }

 private:
  // The one-step and placement condition scales the windows show now.
  static constexpr int kScalePasses = 8;
  static constexpr double kScaleSettled = 1.01;  // a pass that widens less has converged
  double ConditionScale() const;
  // The condition scale `windows` show: the smallest fixed point of reading them at the cap it sets.
  double ScaleOf(const std::vector<const ResidualWindow*>& windows) const;
  // At a flight's second step, when no window holds a distance yet: the scale the distances of
  // this frame's messages (and the receiver's own state) show, as the young windows holding
  // them will show it at the next step.
  double SecondStepScale(const Frame& frame) const;
  double PlacementScale() const;
  // Message verdict k from its track's assessment `a`.
  void Judge(const Frame& frame, size_t k, const TrackAssessment& a, double scale,
             const FilterContext& context, MessageVerdict& v) const;

  const DynamicsModel& model_;
  std::map<int, SenderTrack> tracks_;
  // Each link's recent residual level and the receiver's own state's track and level (the
  // condition scale's evidence; the own state is the one link no sender controls).
  std::map<int, ResidualWindow> windows_;
  std::map<int, ResidualWindow> placement_windows_;  // of each link's placement distances
  SenderTrack own_track_;
  ResidualWindow own_window_;
};

double DynamicsEngine::ConditionScale() const {
  std::vector<const ResidualWindow*> windows;
  for (const auto& [sender, window] : windows_) windows.push_back(&window);
  windows.push_back(&own_window_);
  return ScaleOf(windows);
}

double DynamicsEngine::ScaleOf(const std::vector<const ResidualWindow*>& windows) const {
  // Which distances count as a condition depends on the scale itself (one far beyond the
  // widened gate is a gross outlier), so the scale is the smallest fixed point of reading the
  // windows at the cap it sets, reached upward from no change: the trigger is then judged
  // exactly as in calibration (at scale 1), and once it fires the windows' distances that the
  // narrower gate left out count at once instead of one step at a time. A wider cap raises
  // every ready window's level (a window it makes ready may lower the statistic): the passes
  // stop when the scale settles, at the bound, or after kScalePasses.
  // Until some window is ready (a flight's first steps), the young windows' levels count.
  double scale = 1;
  for (int pass = 0; pass < kScalePasses; ++pass) {
    const double cap = model_.WindowCap(scale);
    std::vector<double> levels;
    std::vector<double> young;
    int young_distances = 0;
    for (const ResidualWindow* window : windows) {
      if (const auto level = window->Level(cap)) {
        levels.push_back(*level);
      } else if (const auto reading = window->YoungLevel(cap)) {
        young.push_back(reading->level);
        // The most any window holds: a sender can only lower it (a distance beyond the cap),
        // which lowers the shift and so the scale; the fewest would let one sender lift
        // everyone's levels by the shift of one distance.
        young_distances = std::max(young_distances, reading->distances);
      }
    }
    const double next = levels.empty()
                            ? model_.YoungConditionScale(std::move(young), young_distances)
                            : model_.ConditionScale(std::move(levels));
    if (!(next > scale * kScaleSettled)) return next;
    scale = next;
  }
  return scale;
}

double DynamicsEngine::SecondStepScale(const Frame& frame) const {
  // Each window as it will be after this frame's commit, judged at scale 1 as calibration
  // judged them; the young levels of one distance are what calibration read at the next step.
  std::vector<ResidualWindow> next;
  next.reserve(frame.messages.size() + 1);
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    const auto it = tracks_.find(frame.senders[k]);
    if (it == tracks_.end() || !it->second.initialized()) continue;
    const TrackAssessment a = it->second.Assess(model_, frame.senders[k], frame.step,
                                                frame.messages[k], frame.own, nullptr,
                                                CommitPlan::kAsAssessed);
    next.emplace_back().Add(a.distance);
  }
  if (frame.own.size() > 0 && own_track_.initialized()) {
    const TrackAssessment a = own_track_.Assess(model_, -1, frame.step, frame.own,
                                                Eigen::VectorXd(), nullptr, CommitPlan::kAsAssessed);
    next.emplace_back().Add(a.distance);
  }
  std::vector<const ResidualWindow*> windows;
  for (const ResidualWindow& w : next) windows.push_back(&w);
  return ScaleOf(windows);
}

double DynamicsEngine::PlacementScale() const {
  std::vector<double> placement_levels;
  const double cap = model_.placement().WindowCap();
  for (const auto& [sender, window] : placement_windows_) {
    if (const auto level = window.Level(cap)) placement_levels.push_back(*level);
  }
  return model_.placement().ConditionScale(std::move(placement_levels),
                                           model_.options().max_condition_scale);
}

void DynamicsEngine::Judge(const Frame& frame, size_t k, const TrackAssessment& a, double scale,
                           const FilterContext& context, MessageVerdict& v) const {
  v.score = DynamicsModel::ScoreOf(model_.EvidenceDistance(a, scale));
  // The score is finite or -inf (an overflowed distance); trust is then exactly 0.
  const double z = (v.score - model_.score_threshold()) / model_.score_spread();
  v.trust = std::isfinite(z) ? 1 / (1 + std::exp(-z)) : (z > 0 ? 1.0 : 0.0);
  v.trusted = a.trusted;
  v.output = frame.messages[k];
  if (a.trusted) return;
  if (context.recovery != RecoveryMethod::kModel) {
    context.RecoverFromHistory(frame.step, v);
  } else if (a.recoverable) {
    v.output = a.estimate;
    v.recovered = true;
  } else {
    v.output.resize(0);
    v.withheld = true;
  }
}

void DynamicsEngine::Evaluate(const Frame& frame, const FilterContext& context,
                              FrameVerdict& verdict,
                              std::vector<TrackAssessment>* assessments) const {
  const size_t n = frame.messages.size();
  verdict.messages.resize(n);
  if (assessments != nullptr) assessments->resize(n);
  const bool no_distance_yet =
      own_window_.empty() && std::all_of(windows_.begin(), windows_.end(),
                                         [](const auto& w) { return w.second.empty(); });
  const double scale = no_distance_yet ? SecondStepScale(frame) : ConditionScale();
  verdict.condition_scale = scale;
  const double placement_scale = PlacementScale();
  const SenderTrack none;
  for (size_t k = 0; k < n; ++k) {
    MessageVerdict& v = verdict.messages[k];
    v.sender = frame.senders[k];
    const auto it = tracks_.find(v.sender);
    const SenderTrack& track = it == tracks_.end() ? none : it->second;
    TrackAssessment a = track.Assess(model_, v.sender, frame.step, frame.messages[k], frame.own,
                                     nullptr, CommitPlan::kEither, scale, placement_scale);
    Judge(frame, k, a, scale, context, v);
    if (assessments != nullptr) (*assessments)[k] = std::move(a);
  }
}

std::optional<Eigen::VectorXd> DynamicsEngine::PredictAbsent(int sender, const Frame& frame,
                                                             const FilterContext& context) const {
  const auto track = tracks_.find(sender);
  if (context.recovery != RecoveryMethod::kModel || track == tracks_.end() ||
      !track->second.initialized()) {
    return std::nullopt;
  }
  return track->second.Predicted(model_, frame.step);
}

void DynamicsEngine::Commit(const Frame& frame, const FrameVerdict& verdict,
                            const std::vector<TrackAssessment>& assessments) {
  for (size_t k = 0; k < frame.messages.size(); ++k) {
    const MessageVerdict& v = verdict.messages[k];
    // The track keeps its own re-acquisition rule.
    SenderTrack& track = tracks_[v.sender];
    if (track.initialized()) {
      windows_[v.sender].Add(assessments[k].distance);
      if (assessments[k].placement_distance >= 0) {
        placement_windows_[v.sender].Add(assessments[k].placement_distance);
      }
    }
    track.Commit(model_, frame.step, frame.messages[k], assessments[k], v.trusted);
  }
  if (frame.own.size() > 0) {
    // The receiver's own state: always believed, its residuals are conditions, not attacks.
    const bool first = !own_track_.initialized();
    const TrackAssessment a = own_track_.Assess(model_, -1, frame.step, frame.own,
                                                Eigen::VectorXd(), nullptr, CommitPlan::kEither);
    if (!first) own_window_.Add(a.distance);
    own_track_.Commit(model_, frame.step, frame.own, a, true);
  }
}

class FittedFeatures final : public FittedFamily {
 public:
  FittedFeatures(FeatureExtractor extractor, std::shared_ptr<const TrustModel> trust)
      : extractor_(std::move(extractor)), models_{std::move(trust), nullptr} {}

  int input_dimension() const override { return extractor_.dimension(); }
  double threshold() const override { return models_.trust->threshold(); }
  int64_t fit_vectors() const override { return models_.trust->fit_rows(); }
  int64_t calibration_vectors() const override { return models_.trust->calibration_rows(); }
  size_t MemoryBytes() const override { return sizeof(*this) + models_.trust->MemoryBytes(); }
  // The inter-agent features have one slot per other sender of the baseline's frames.
  absl::Status CheckSenderCount(int senders, int baseline_senders) const override {
    if (senders <= baseline_senders) return absl::OkStatus();
    return absl::InvalidArgumentError(absl::StrCat(
        "frame has ", senders, " messages, the detector was fitted on ", baseline_senders,
        " senders per frame (at most that many: missing ones are predicted)"));
  }
  const FamilyModels& models() const override { return models_; }
  std::unique_ptr<FilterEngine> NewEngine(const FilterModel& model) const override {
    return std::make_unique<FeatureEngine>(model, extractor_, *models_.trust);
  }

 private:
  FeatureExtractor extractor_;
  FamilyModels models_;
};

class FittedDynamics final : public FittedFamily {
 public:
  explicit FittedDynamics(std::shared_ptr<const DynamicsModel> dynamics)
      : models_{nullptr, std::move(dynamics)} {}

  int input_dimension() const override { return models_.dynamics->schema().message_size; }
  double threshold() const override { return models_.dynamics->score_threshold(); }
  int64_t fit_vectors() const override { return models_.dynamics->fit_pairs(); }
  int64_t calibration_vectors() const override { return models_.dynamics->calibration_messages(); }
  size_t MemoryBytes() const override { return sizeof(*this) + models_.dynamics->MemoryBytes(); }
  // A track per sender: a sender the baseline never had is tracked like any other.
  absl::Status CheckSenderCount(int, int) const override { return absl::OkStatus(); }
  const FamilyModels& models() const override { return models_; }
  std::unique_ptr<FilterEngine> NewEngine(const FilterModel&) const override {
    return std::make_unique<DynamicsEngine>(*models_.dynamics);
  }

 private:
  FamilyModels models_;
};

}  // namespace

std::shared_ptr<const FittedFamily> FeatureFamily(FeatureExtractor extractor,
                                                  std::shared_ptr<const TrustModel> trust) {
  return std::make_shared<FittedFeatures>(std::move(extractor), std::move(trust));
}

std::shared_ptr<const FittedFamily> DynamicsFamily(std::shared_ptr<const DynamicsModel> dynamics) {
  return std::make_shared<FittedDynamics>(std::move(dynamics));
}

}  // namespace tif
