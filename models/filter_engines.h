// The detector families behind AgentFilter, one engine each: what a family keeps per sender and
// how it judges and commits a receiver's frames. The feature engine (the paper's LOF, Isolation
// Forest and autoencoder) keeps each sender's temporal reference and re-synchronises it; the
// dynamics engine keeps each sender's track, each link's residual window and the receiver's own
// track. AgentFilter keeps what every family shares (trusted histories, when each sender was last
// heard, the order of steps) and passes it in as a FilterContext.
//
// An engine belongs to one AgentFilter and reads the FilterModel that filter holds (which must
// outlive it); like AgentFilter it is not thread-safe.
#ifndef TIF_MODELS_FILTER_ENGINES_H_
#define TIF_MODELS_FILTER_ENGINES_H_

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "Eigen/Core"
#include "models/agent_filter.h"
#include "models/dynamics_model.h"
#include "models/recovery.h"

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

// The engine of `model`'s detector family. REQUIRES: `model` outlives it.
std::unique_ptr<FilterEngine> MakeFilterEngine(const FilterModel& model);

}  // namespace tif

#endif  // TIF_MODELS_FILTER_ENGINES_H_
