// The per-agent trust filter: features -> detector -> decision -> recovery (paper 5.1 to 5.4).
//
// A receiving agent holds, at each step, a Frame: its own state and one message from each sender.
// FilterModel is what fitting on normal operation produces (immutable, shared); AgentFilter is the
// mutable per-agent state that uses it (temporal references and trusted histories per sender).
//
// Temporal reference. The temporal and motion features compare a message with an earlier one of
// the same sender. With kLastTrusted (the default) that is the sender's last *trusted* message,
// and the change is divided by the steps elapsed since it: a compromised message never becomes
// the yardstick, so a persistent offset or freeze keeps being compared with the last good value,
// and the first clean message after a compromised run is compared with that value across the gap
// (per-step change, so ordinary motion over the gap still looks ordinary). With kLastReceived the
// reference is whatever arrived last: the paper's "previous observation". Then an offset is seen
// only at its first and last step (the jumps), a freeze only as zero change, and the first clean
// message after a compromised one is itself a jump and is typically flagged.
//
// Re-synchronisation. A reference that stays fixed while its sender keeps moving can lock a clean
// sender out: after one false alarm during a manoeuvre, the motion features compare every later
// message with a velocity the sender no longer has, so it is never trusted again (`tif-sim
// fpr-report` counts such runs; docs/evaluation.md has its figures). So after `resync_after`
// consecutive untrusted messages from one sender (the family's default in
// models/detector_defaults.h), the current message becomes its reference anyway (it is still
// reported untrusted and recovered at that step). This bounds a false-alarm cascade to
// resync_after steps; the price is that a compromise lasting longer than that looks temporally
// normal afterwards, and only the inter-agent and formation features can still see it.
//
// Consensus. Inter-agent and formation features compare a message with the other messages of
// the step, so one grossly corrupted sender would make every other sender look odd too. When
// the first pass flags messages and the configuration uses those groups, a second pass scores
// every message again with each flagged message replaced, as seen by the others, by its
// recovered value: an untrusted message is not the yardstick for the rest. The second look can
// only clear a message (each keeps the better-scoring of its two decisions).
//
// Score vs Filter. Score computes verdicts against the current context and changes nothing.
// Filter computes the same verdicts, then commits them: trusted messages join the sender's
// history (and become its reference); untrusted ones are replaced by the recovered message and
// change the reference only under kLastReceived. Frames of one agent must have increasing steps;
// Reset (episode boundary) clears every sender's state.
//
// The dynamics detector (DetectorKind::kDynamics, the default of the service) replaces features,
// detector and the temporal reference above by a learned one-step model and a per-sender track
// (dynamics_model.h); recovery "model" is that track's estimate. The feature configuration is
// then "dynamics"; history-based recoveries still work with it.
//
// Nothing to recover from. An untrusted message from a sender with no trusted history (and, for
// the dynamics detector, no track) is `withheld`: its output is empty and it must not reach the
// policy as if it were trusted; what to show the policy instead is the caller's choice.
//
// Fitting. FilterModel::Fit takes recorded baseline episodes (what the agent received at each step
// of normal operation) and builds the feature matrix with the same FeatureTracker the filter
// uses, with every message trusted. The last `calibration_fraction` of the episodes (at least one
// when there are two or more) are held out: the detector is fitted on the others and the threshold
// is the contamination percentile of the held-out episodes' scores (trust_model.h). Splitting by
// episode matters: successive steps of one episode are near-copies of each other. When separate
// calibration episodes are given (clean flights flown with the filter in the loop), every baseline
// episode is fitted on and the threshold comes from the calibration episodes.
#ifndef TIF_MODELS_AGENT_FILTER_H_
#define TIF_MODELS_AGENT_FILTER_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/detector_defaults.h"
#include "models/dynamics_model.h"
#include "models/features.h"
#include "models/message_schema.h"
#include "models/recovery.h"
#include "models/trust_model.h"

namespace tif {

struct Frame {
  int64_t step = 0;
  Eigen::VectorXd own;                    // the receiver's own state; may be empty (then in every frame)
  std::vector<int> senders;               // distinct sender ids
  std::vector<Eigen::VectorXd> messages;  // parallel to senders, schema layout
};
using Episode = std::vector<Frame>;

enum class TemporalReference : uint32_t { kLastTrusted = 0, kLastReceived = 1 };
std::string TemporalReferenceName(TemporalReference r);
absl::StatusOr<TemporalReference> TemporalReferenceByName(const std::string& name);

// FilterSpec::resync_after's "the detector family's default" (kFeatureResyncAfter or
// kDynamicsResyncAfter of models/detector_defaults.h), which WithFamilyDefaults resolves.
inline constexpr int kResyncAfterFamilyDefault = -1;

// Defaults: models/detector_defaults.h (the feature detectors' ones where families differ,
// except resync_after, which is its family's).
struct FilterSpec {
  std::string configuration = defaults::kFeatureConfiguration;
  MessageSchema schema;  // required
  DetectorSpec detector;
  double calibration_fraction = defaults::kCalibrationFraction;
  TemporalReference temporal_reference = TemporalReference::kLastTrusted;
  RecoveryMethod recovery = RecoveryMethod::kHistoricalAverage;
  int history_window = defaults::kHistoryWindow;
  // Untrusted messages in a row before a sender is re-synchronised (feature detectors) or its
  // track re-acquired (dynamics); 0: never.
  int resync_after = kResyncAfterFamilyDefault;
};

// `spec` with each value left to its detector family (resync_after) set to that family's
// default. Fit resolves a spec with it, and so does the proto conversion for the fields a
// request leaves out, so that the library and the service agree on every family's defaults.
FilterSpec WithFamilyDefaults(FilterSpec spec);

// The configuration name of the dynamics detector (it uses no Table 1 features).
inline constexpr char kDynamicsConfiguration[] = "dynamics";

// Per-sender temporal references, shared by fitting and filtering so that features at fit time
// and at serve time come from the same code. Not thread-safe.
class FeatureTracker {
 public:
  explicit FeatureTracker(const FeatureExtractor* extractor) : extractor_(extractor) {}
  // One row per message of the frame, in frame order. REQUIRES: frame validated.
  Eigen::MatrixXd Extract(const Frame& frame) const;
  // The same, but message j appears to the others' inter-agent and formation features as
  // `as_other[j]` (the message under test is always the received one).
  Eigen::MatrixXd Extract(const Frame& frame, const std::vector<Eigen::VectorXd>& as_other) const;
  // Makes message k the reference of its sender when `becomes_reference[k]`.
  void Commit(const Frame& frame, const std::vector<bool>& becomes_reference);
  void Reset() { references_.clear(); }

 private:
  struct Reference {
    Eigen::VectorXd message;
    int64_t step;
  };
  const FeatureExtractor* extractor_;
  std::map<int, Reference> references_;
};

class FittedFamily;  // models/filter_engines.h

// Immutable after Fit; shared as std::shared_ptr<const FilterModel>. What differs by detector
// family is its FittedFamily (models/filter_engines.h), chosen once by Fit or FromBytes.
class FilterModel {
 public:
  // Version 2 added the dynamics detector; version 1 files (feature detectors) still load.
  static constexpr uint32_t kFormatVersion = 2;

  // Fits `spec` with its family's defaults resolved (WithFamilyDefaults: spec() holds them).
  // INVALID_ARGUMENT for an invalid spec or schema, an unknown configuration, empty or
  // inconsistent frames, or a baseline too small for the detector. `calibration` (optional):
  // clean episodes that only set the threshold (see the file comment).
  static absl::StatusOr<std::shared_ptr<const FilterModel>> Fit(
      const std::vector<Episode>& baseline, const FilterSpec& spec,
      const std::vector<Episode>& calibration = {});

  // INVALID_ARGUMENT naming the field when a frame does not match what the model was fitted on
  // (duplicate senders, own state presence, message sizes, NaN/Inf, more senders than the
  // baseline's frames had for the feature detectors). A frame may lack any sender's message,
  // or have none (a lossy link): missing senders are predicted (FrameVerdict::absent).
  absl::Status ValidateFrame(const Frame& frame) const;

  const FilterSpec& spec() const { return spec_; }
  const FittedFamily& family() const { return *family_; }
  // The dynamics detector, or null for a feature detector.
  const DynamicsModel* dynamics() const;
  const std::shared_ptr<const DynamicsModel>& shared_dynamics() const;
  // REQUIRES: a feature detector (dynamics() == nullptr).
  const TrustModel& trust_model() const;
  int num_senders() const { return num_senders_; }
  bool has_own() const { return has_own_; }
  // What the detector looks at per message: features, or the message itself (dynamics).
  int feature_dimension() const;
  // Decision threshold on the reported score (trusted iff score >= threshold).
  double threshold() const;
  // Vectors fitted on (one-step pairs for dynamics) and vectors that set the threshold.
  int64_t fit_vectors() const;
  int64_t calibration_vectors() const;
  int64_t baseline_vectors() const { return fit_vectors() + calibration_vectors(); }
  size_t MemoryBytes() const;

  std::string ToBytes() const;  // sealed "TIFFLT", version, checksum
  static absl::StatusOr<std::shared_ptr<const FilterModel>> FromBytes(absl::string_view bytes);

 private:
  FilterModel(FilterSpec spec, int num_senders, bool has_own,
              std::shared_ptr<const FittedFamily> family)
      : spec_(std::move(spec)),
        num_senders_(num_senders),
        has_own_(has_own),
        family_(std::move(family)) {}
  // Each family's fit, on the baseline Fit has checked; the last `held_out` baseline episodes
  // and the calibration episodes set the threshold.
  static absl::StatusOr<std::shared_ptr<const FittedFamily>> FitFeatures(
      const std::vector<Episode>& baseline, int held_out, const std::vector<Episode>& calibration,
      const FilterSpec& spec, const FeatureConfiguration& configuration, int num_senders,
      bool has_own);
  static absl::StatusOr<std::shared_ptr<const FittedFamily>> FitDynamics(
      const std::vector<Episode>& baseline, int held_out, const std::vector<Episode>& calibration,
      const FilterSpec& spec, bool has_own);
  // What a stored filter model holds, its fields in order (models/stored_format.h), and the
  // model they describe once checked.
  struct Stored;
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  static absl::StatusOr<std::shared_ptr<const FilterModel>> FromStored(Stored stored,
                                                                       ByteReader& r);

  FilterSpec spec_;
  int num_senders_;
  bool has_own_;
  std::shared_ptr<const FittedFamily> family_;
};

struct MessageVerdict {
  int sender = 0;
  double score = 0;
  double trust = 1;
  bool trusted = true;
  bool recovered = false;  // output is a recovered message, not the received one
  bool withheld = false;   // untrusted and nothing to recover from: output is empty
  // No message came from this sender this step (a lost packet, a sender out of range); the
  // output is where the filter expects it (recovered), and nothing was judged: score 0,
  // trust 0, trusted false. Only in FrameVerdict::absent.
  bool missing = false;
  Eigen::VectorXd output;  // what the policy should see (empty when withheld)
};

struct FrameVerdict {
  int64_t step = 0;
  std::vector<MessageVerdict> messages;  // in frame order
  // Senders this filter has heard in the episode that sent nothing this step, for at most
  // kMaxAbsentSteps steps after their last message, in sender order (missing = true): a lost
  // packet is not a compromise; the policy is shown the sender's predicted (dynamics) or
  // recovered (feature detectors) message instead of losing the peer. Longer absences are not
  // listed: the sender has left, and a prediction that old is no estimate.
  std::vector<MessageVerdict> absent;
  // How much the gates are widened for a change of conditions this receiver's links show
  // together (DynamicsModel::ConditionScale); 1 in baseline conditions and for feature detectors.
  double condition_scale = 1;
};

// Steps an absent sender is still predicted for (FrameVerdict::absent).
inline constexpr int64_t kMaxAbsentSteps = 30;

class FilterEngine;    // models/filter_engines.h
struct FilterContext;  // models/filter_engines.h

// Not thread-safe: the owner (the service's registry) serialises calls per agent. What a
// detector family keeps per sender is its engine's (models/filter_engines.h); the filter keeps
// what every family shares.
class AgentFilter {
 public:
  explicit AgentFilter(std::shared_ptr<const FilterModel> model);
  ~AgentFilter();
  AgentFilter(AgentFilter&&) noexcept;
  AgentFilter& operator=(AgentFilter&&) noexcept;

  absl::StatusOr<FrameVerdict> Score(const Frame& frame) const;
  absl::StatusOr<FrameVerdict> Filter(const Frame& frame);
  void Reset();
  // What Score and Filter check before they change anything: OK exactly when they would accept
  // `frame` now (the model's layout, and a step after the last one filtered).
  absl::Status CheckFrame(const Frame& frame) const;

  const std::shared_ptr<const FilterModel>& model() const { return model_; }
  // Swaps the model (refit) and resets every sender's state, which belonged to the old features.
  void set_model(std::shared_ptr<const FilterModel> model);
  RecoveryMethod recovery() const { return recovery_; }
  void set_recovery(RecoveryMethod method) { recovery_ = method; }
  int64_t last_step() const { return last_step_; }

 private:
  FilterContext Context() const;
  // `assessments` (dynamics only, may be null) receives each message's track assessment.
  absl::StatusOr<FrameVerdict> Evaluate(const Frame& frame,
                                        std::vector<TrackAssessment>* assessments) const;
  // The predicted messages of the absent senders (FrameVerdict::absent).
  void PredictAbsent(const Frame& frame, FrameVerdict& verdict) const;

  std::shared_ptr<const FilterModel> model_;
  RecoveryMethod recovery_;
  std::unique_ptr<FilterEngine> engine_;    // of the model's detector family
  std::map<int, SenderHistory> histories_;  // trusted messages per sender
  std::map<int, int64_t> last_heard_;       // step of each sender's last message this episode
  int64_t last_step_ = -1;
  bool started_ = false;
};

}  // namespace tif

#endif  // TIF_MODELS_AGENT_FILTER_H_
