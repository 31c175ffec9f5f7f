// The detector families behind FilterModel and AgentFilter. Each family has its fitted part
// (FittedFamily: what fitting produced, immutable, held by the FilterModel) and its engine
// (FilterEngine: what the family keeps per sender and how it judges and commits a receiver's
// frames). The feature family (the paper's LOF, Isolation Forest and autoencoder) holds the
// features and the fitted TrustModel, and its engine keeps each sender's temporal reference and
// re-synchronises it; the dynamics family holds the DynamicsModel, and its engine keeps each
// sender's track, each link's residual window and the receiver's own track. AgentFilter keeps
// what every family shares (trusted histories, when each sender was last heard, the order of
// steps) and passes it in as a FilterContext.
//
// The family is chosen once, when a model is fitted or loaded; FilterModel and AgentFilter ask
// their family, never which family it is. An engine belongs to one AgentFilter and reads the
// FilterModel that filter holds (which must outlive it); like AgentFilter it is not thread-safe.
#ifndef TIF_MODELS_FILTER_ENGINES_H_
#define TIF_MODELS_FILTER_ENGINES_H_

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "models/agent_filter.h"
#include "models/dynamics_model.h"
#include "models/features.h"
#include "models/recovery.h"
#include "models/trust_model.h"

namespace tif {

// What AgentFilter shares with its engine while a frame is judged.
struct FilterContext {
  const FilterModel& model;
  RecoveryMethod recovery;
  const std::map<int, SenderHistory>& histories;  // trusted messages per sender
  const std::map<int, int64_t>& last_heard;       // step of each sender's last message

  // The sender's message recovered from its trusted history at `step`, or none.
  std::optional<Eigen::VectorXd> Recover(int sender, int64_t step) const;
  // v.output recovered from v.sender's history (recovered), or empty (withheld).
  void RecoverFromHistory(int64_t step, MessageVerdict& v) const;
  // Senders heard in this episode, within kMaxAbsentSteps, that are not in `frame`.
  std::vector<int> AbsentSenders(const Frame& frame) const;
};

class FilterEngine {
 public:
  virtual ~FilterEngine() = default;

  // Fills verdict.messages (in frame order) and verdict.condition_scale; `assessments` (may be
  // null) receives what Commit needs. Changes nothing. REQUIRES: the frame was validated.
  virtual void Evaluate(const Frame& frame, const FilterContext& context, FrameVerdict& verdict,
                        std::vector<TrackAssessment>* assessments) const = 0;
  // The output shown for a sender absent from `frame` when the engine predicts it itself;
  // none when the history is to recover it.
  virtual std::optional<Eigen::VectorXd> PredictAbsent(int sender, const Frame& frame,
                                                       const FilterContext& context) const = 0;
  // Commits the verdicts Evaluate gave for `frame` (with its `assessments`).
  virtual void Commit(const Frame& frame, const FrameVerdict& verdict,
                      const std::vector<TrackAssessment>& assessments) = 0;
  // An episode boundary: forgets every sender.
  virtual void Reset() = 0;
};

// A family's fitted model, as the stored format keeps it (models/agent_filter.cc) and as callers
// that need one family's internals read it: exactly one of the two is set.
struct FamilyModels {
  std::shared_ptr<const TrustModel> trust;        // the feature detectors
  std::shared_ptr<const DynamicsModel> dynamics;  // the dynamics detector
};

// What fitting one detector family produced: the part of a FilterModel that differs by family.
// Immutable; shared by the model's copies and read by every AgentFilter of the model.
class FittedFamily {
 public:
  virtual ~FittedFamily() = default;

  // What the detector looks at per message: features, or the message itself (dynamics).
  virtual int input_dimension() const = 0;
  // Decision threshold on the reported score (trusted iff score >= threshold).
  virtual double threshold() const = 0;
  // Vectors fitted on (one-step pairs for dynamics) and vectors that set the threshold.
  virtual int64_t fit_vectors() const = 0;
  virtual int64_t calibration_vectors() const = 0;
  virtual size_t MemoryBytes() const = 0;
  // OK when a frame of `senders` messages can be judged by a model whose baseline frames held at
  // most `baseline_senders`; INVALID_ARGUMENT saying why not.
  virtual absl::Status CheckSenderCount(int senders, int baseline_senders) const = 0;
  virtual const FamilyModels& models() const = 0;
  // The engine of one AgentFilter of `model`, the FilterModel that holds this family (it must
  // outlive the engine).
  virtual std::unique_ptr<FilterEngine> NewEngine(const FilterModel& model) const = 0;
};

// The feature detectors' fitted part: the features (`extractor`) and the TrustModel on them.
std::shared_ptr<const FittedFamily> FeatureFamily(FeatureExtractor extractor,
                                                  std::shared_ptr<const TrustModel> trust);
// The dynamics detector's fitted part.
std::shared_ptr<const FittedFamily> DynamicsFamily(std::shared_ptr<const DynamicsModel> dynamics);

}  // namespace tif

#endif  // TIF_MODELS_FILTER_ENGINES_H_
