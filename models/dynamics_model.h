// The default detector: a model of how a sender's successive messages evolve in normal operation,
// learned from the baseline, and a per-sender track that predicts each next message from it.
//
// Why. In normal flight a sender's messages obey relations among themselves: in this project's
// simulator p_t = p_{t-1} + v_t dt holds exactly, a real drone obeys it up to sensor noise, and
// another simulator obeys its own version. A compromised message (noise, offset, replay, random
// values) breaks such a relation against where the sender really is. The relation is not
// hard-coded: it is whatever linear one-step structure the baseline shows, with the scale of its
// residuals, so that a noiseless simulator gets a razor-sharp test and a noisy one an honest one.
//
// The model (fitted by least squares on consecutive baseline messages of every sender, and of the
// receiver's own state):
//     m_t = F m_{t-1} + e_t,   e_t ~ (0, Q)
// with F = I + G S, S selecting the velocity block of the schema (translation invariant: only
// velocities predict a change; without a velocity block F = I, a random walk), G learned, and Q
// the full covariance of the one-step residuals. Q's near-null directions are the exact
// relations (in the simulator: position change minus dt times the new velocity); a floor of
// 1e-12 of Q's mean variance keeps it invertible.
//
// Sensor noise. Messages are m = s + n with a state s_t = F s_{t-1} + w_t; the residual's
// lag-one autocovariance gives the noise R (E[e_t e_{t-1}'] = -F R for white noise) and
// W = Q - R - F R F' the state's own change. Without sensor noise (the noiseless simulator) R = 0
// and W = Q. Replays: when the baseline never repeats a message bit for bit, an exact repeat of
// the previous message is a replay (flagged, and never used as evidence of anything). Fields
// that wrap around (periodic_fields.h: a heading, a counter) are found in the baseline too;
// every difference the model takes of them (residuals, innovations, chains) goes the short way
// round, and its estimates hold them in the field's range.
//
// The track (SenderTrack) keeps, per sender, an estimate of its state (mean, covariance):
//   - predict: mean <- F mean, P <- F P F' + W, once per elapsed step;
//   - the message's innovation r = m - mean and its distance d2 = r' (P + R)^-1 r, divided, while
//     the track has only predicted since its last trusted message, by the learned horizon scale
//     (HorizonScale: a sender that accelerates for several steps goes farther than a random walk);
//   - trusted (d2 <= threshold): a Kalman update (without sensor noise the state becomes the
//     message, P = 0), so a clean sender is always judged against one step of its own motion;
//   - untrusted: the state stays the prediction (the reference never goes stale: it moves on
//     with the sender). With `velocity_aided`, while the track is anchored (a trusted message
//     that followed from its predecessor, or a sender's first message, was its last update and
//     every untrusted step since was aided or was the first), the velocity block of a message
//     that is not a replay and is within velocity_threshold of the prediction (one step's change)
//     is a robust measurement of the state (its noise grows with its distance), so a compromise
//     of the positions alone (an offset) leaves the track on the true path;
//   - the recovered message (RecoveryMethod::kModel) is the state after that update.
// The uncertainty grows while a sender is untrusted, so one false alarm does not start a cascade:
// the next clean message is judged against a two-step prediction with a two-step spread.
//
// First message of a sender (no track yet). Nothing temporal to compare with; with the
// receiver's own state and a position block, the message is trusted when the sender is within
// context_bound of the receiver (1.25 x the largest distance between two drones in the baseline),
// else untrusted with nothing to recover from (the caller must not feed it to the policy).
//
// Context. The baseline also gives, per sender, where it flies relative to the receiver and how
// fast relative to it (the formation): in the receiver's heading frame (a formation that turns
// with its heading) or along world axes (one that keeps its axes), whichever frame its baseline
// positions spread least in.
//
// Re-acquisition. A track that was wrong from the start (a compromised first message, a sender
// that jumped) would reject its sender for ever. When `context_after` consecutive untrusted
// messages follow from each other, fit the formation (context distance within
// context_threshold) and the track's estimate does not, the track is what is wrong and restarts.
// Self-consistency alone (`resync_after` consecutive untrusted messages that follow from each
// other) restarts a track only where there is no context to ask (no own state, a hovering
// receiver, a sender the baseline did not have): a lie that keeps its own chain (an offset, a
// replay, a spoof) would otherwise earn trust back just by persisting.
//
// Placement (placement.h). A lie that keeps p_t = p_{t-1} + v_t dt with normal accelerations (a
// spoofed velocity bias and the position it integrates to, a ramping one) passes the one-step
// test at every message; it cannot stay in the sender's slot in the formation. A CUSUM of how
// far beyond the slot's baseline spread the sender's trusted messages sit flags the sender while
// it is over an alarm set by `placement_share` of the budget; such a message is not trusted, its
// velocity never aids the track, and the track is never re-acquired onto it.
//
// Bounded recovery. An untrusted message's prediction is fused with where the formation puts
// the sender (FuseContext, `context_prior`): over a few steps the prediction is much tighter
// than the formation's spread and barely moves; over a long compromise it widens and the
// formation holds it, so the recovery stays near the sender's place instead of drifting off by
// dead reckoning, and a track that was wrong is drawn back to where a genuine sender flies.
//
// Changed conditions. When the residuals of most of a receiver's links and of its own state grow
// together (noisier sensors, faster flight), every gate widens by the condition scale
// (ConditionScale), bounded by `max_condition_scale`; a minority of links cannot move it.
//
// Calibration. A false alarm changes what the next message is judged against, so the threshold
// is chosen with the tracks' own decisions in the loop: the smallest distance of the n held-out
// clean messages for which running the tracks over the calibration episodes with it flags k
// messages with (k + 1) / (n + 1) <= budget (the split-conformal rank; a bisection over the
// sorted distances). For calibration flights exchangeable with the flights in use this bounds
// the expected share of clean messages flagged by the budget, up to 1 / (n + 1); messages within
// a flight are dependent (a drone's first steps from rest are its largest accelerations), so a
// single flight's share varies around it, and the evaluation measures it in closed loop. The
// calibration episodes should be clean flights flown with the filter in the loop (the client does
// that); without them they are the held-out baseline episodes.
//
// Cost. The fit's track runs (horizon, start and calibration) use a random sample of a big
// baseline, with a fixed seed: at most 5,000 horizon starting points, 1,000 sequences for the
// start scales and 25,000 calibration messages (whole sequences); F, Q, R and the context use
// every message. A 64-drone swarm's receiver has over a million baseline messages from 100
// flights; the sampled runs keep its fit near two seconds (bench/swarm_scale_bench.cc).
#ifndef TIF_MODELS_DYNAMICS_MODEL_H_
#define TIF_MODELS_DYNAMICS_MODEL_H_

#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Cholesky"
#include "absl/status/statusor.h"
#include "models/byte_io.h"
#include "models/detector_defaults.h"
#include "models/link_sequence.h"
#include "models/message_schema.h"
#include "models/periodic_fields.h"
#include "models/placement.h"
#include "models/residual_window.h"

namespace tif {

struct DynamicsOptions {
  double false_alarm_budget = defaults::kFalseAlarmBudget;  // (0, 0.5]
  double velocity_gate_quantile = 0.999;  // of one-step velocity distances, for velocity_aided
  bool velocity_aided = true;
  int resync_after = defaults::kDynamicsResyncAfter;  // 0: never re-acquire
  int context_after = 3;   // 0: no context re-acquisition
  double context_quantile = 0.99;  // of baseline context distances: context_threshold
  // Bound of the condition scale (ConditionScale): how much wider than the baseline's the
  // residuals of every sender may become (noisier sensors, faster flight) before the gate
  // stops following them. In units of d2, so 25 follows sensor noise up to 5x the baseline's.
  double max_condition_scale = defaults::kMaxConditionScale;  // >= 1; 1: no adaptation
  // Untrusted messages: fuse the track's prediction with where the formation puts the sender
  // (FuseContext), so that a long-untrusted sender's recovery stays bounded.
  bool context_prior = true;
  // The share of the false-alarm budget the placement evidence (placement.h) may spend on clean
  // flights; the one-step threshold is calibrated with it in the loop, so the total stays within
  // the budget. 0: no placement evidence.
  double placement_share = defaults::kPlacementShare;  // [0, 1)
};


class DynamicsModel;

// What judging one message against a track gives (Assess), and what committing it does (Commit).
struct TrackAssessment {
  double distance = 0;      // d2, or the context distance for a first message
  bool chained = false;     // follows from the previous message received (one-step model)
  bool aided = false;       // the prediction used the message's velocity block
  // Context distances (DynamicsModel::ContextDistance) of the message and of the track's
  // estimate; -1 when there is no context (no own state, hovering receiver, unknown sender).
  double context_message = -1;
  double context_track = -1;
  // The placement evidence's sum after this message, and whether it says the sender is
  // displaced (then the message is not trusted, whatever its one-step distance).
  double placement = 0;
  bool displaced = false;
  // The message's placement distance (PlacementEvidence::Distance, before any condition scale);
  // -1 when it was not measured (no slot, or the one-step test did not trust the message).
  double placement_distance = -1;
  bool trusted = true;
  // An untrusted message that follows from the track's last trusted state by the one-step model
  // alone (SenderTrack::Connects).
  bool connects = false;
  bool recoverable = true;  // an estimate of the sender's state exists
  Eigen::VectorXd estimate; // the state after this message (the recovered message when untrusted)
  // The state the track moves to if the message is not trusted (empty for a first message).
  Eigen::VectorXd prediction;
  Eigen::MatrixXd covariance;
  // With sensor noise: the state if the message is trusted (a Kalman update). When the track
  // was on its settled sequence (DynamicsModel::SettledStep), `settled` is the entry used and
  // the updated covariance is that entry's (updated_covariance stays empty); else -1.
  Eigen::VectorXd updated_mean;
  Eigen::MatrixXd updated_covariance;
  int settled = -1;
};

// A track's prediction k steps ahead, kept by a caller that assesses one track at later and
// later steps without committing (the fit's horizon runs): the next prediction continues from it
// instead of starting again at the track's state. The same operations in the same order, so the
// same bits. Invalid once the track commits.
struct TrackPrediction {
  int64_t steps = 0;  // 0: none yet
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
};

// What the caller of Assess will commit: either decision (the oracle commits ground truth), or
// the assessment's own (the fit's calibration runs), which spares computing the state of the
// decision not taken (the velocity aid of a trusted message, the update of a rejected one).
enum class CommitPlan { kEither, kAsAssessed };

// Per-(receiver, sender) state. Not thread-safe; owned by one AgentFilter.
class SenderTrack {
 public:
  bool initialized() const { return initialized_; }
  // REQUIRES: message and own (possibly empty) follow the model's schema; step increases.
  // `continued`, when given, is read and updated (see TrackPrediction); `plan`: see CommitPlan.
  // `condition_scale` (DynamicsModel::ConditionScale, >= 1) widens every gate by that factor
  // in d2: the distance reported stays unscaled, the decision and the score use distance /
  // condition_scale.
  TrackAssessment Assess(const DynamicsModel& model, int sender, int64_t step,
                         const Eigen::VectorXd& message, const Eigen::VectorXd& own,
                         TrackPrediction* continued = nullptr,
                         CommitPlan plan = CommitPlan::kEither,
                         double condition_scale = 1, double placement_scale = 1) const;
  // Where the sender is expected at `step` (> the track's step) without a message: the
  // prediction (an absent sender: a lost packet). REQUIRES: initialized().
  Eigen::VectorXd Predicted(const DynamicsModel& model, int64_t step) const;
  int64_t last_received_step() const { return last_received_step_; }
  // Assess's distance alone, for a track that has a state (the fit's horizon runs).
  double PredictedDistance(const DynamicsModel& model, int64_t step,
                           const Eigen::VectorXd& message, TrackPrediction* continued) const;
  // Applies `a` (from Assess on the same arguments); `trusted` may override a.trusted (the
  // oracle baseline commits ground truth).
  void Commit(const DynamicsModel& model, int64_t step, const Eigen::VectorXd& message,
              const TrackAssessment& a, bool trusted);

 private:
  // Assess's placement evidence: the sum after `a` (the one-step decision taken) and whether
  // it displaces the sender, which then is not trusted either.
  void AssessPlacement(const DynamicsModel& model, int sender, int64_t step,
                       const Eigen::VectorXd& message, const Eigen::VectorXd& own,
                       double condition_scale, double placement_scale, TrackAssessment& a) const;
  // Assess for a message that may be rejected: the state the track moves to then (prediction,
  // velocity aid, context), the recovered estimate and whether it follows from the last trusted
  // state (Connects).
  void AssessRejection(const DynamicsModel& model, int sender, int64_t step,
                       const Eigen::VectorXd& message,
                       const Eigen::VectorXd& own, const Eigen::VectorXd& mean,
                       const Eigen::MatrixXd& cov, const Eigen::VectorXd& r, bool replay,
                       double condition_scale, TrackAssessment& a) const;
  // Whether `message` follows from the last trusted state predicted by the one-step model
  // alone (what no untrusted message moved), within kHorizon steps of it.
  bool Connects(const DynamicsModel& model, int64_t step, const Eigen::VectorXd& message,
                double condition_scale) const;
  // Whether Commit restarts the track from an untrusted message: re-acquisition by context, by
  // self-consistency where there is none, or by a chain that follows from the last trusted state.
  bool Reacquires(const DynamicsModel& model, const TrackAssessment& a, bool trusted) const;
  // The innovation's distance divided by the scales of the track's state (horizon or aided,
  // and start).
  double ScaledDistance(const DynamicsModel& model, int64_t step,
                        const Eigen::LDLT<Eigen::MatrixXd>& innovation_cov,
                        const Eigen::VectorXd& innovation) const;
  // Mean and covariance predicted for `step`.
  void Predict(const DynamicsModel& model, int64_t step, Eigen::VectorXd& mean,
               Eigen::MatrixXd& cov, TrackPrediction* continued) const;

  bool initialized_ = false;
  int64_t step_ = 0;
  int64_t first_step_ = 0;  // of the sender's first message
  Eigen::VectorXd mean_;
  Eigen::MatrixXd cov_;
  Eigen::VectorXd last_received_;
  int64_t last_received_step_ = -1;
  int consistent_untrusted_ = 0;
  bool connected_ = false;  // every message of the current untrusted chain Connects
  // The last trusted state predicted by the one-step model alone, at step_ (while untrusted
  // and within kHorizon steps of it).
  Eigen::VectorXd unaided_mean_;
  Eigen::MatrixXd unaided_cov_;
  double placement_ = 0;  // the placement evidence's sum

  bool locked_ = false;    // the state is a received message (not a prediction)
  int64_t trusted_step_ = -1;   // step of the last update from a trusted message
  bool aided_since_trusted_ = false;  // a message's velocity aided the track since then
  bool anchored_ = false;  // see Assess: velocity aid is allowed
  // The DynamicsModel::SettledStep whose covariance cov_ is, bit for bit; -1 when it is none.
  int settled_ = -1;
};

// Immutable after Fit; shared as std::shared_ptr<const DynamicsModel>; safe to use concurrently.
class DynamicsModel {
 public:
  // `fit` sequences learn F and Q (each needs two or more consecutive steps to contribute);
  // `calibration` sets the threshold (when empty, the threshold is set on `fit` itself).
  // INVALID_ARGUMENT for a bad budget, too few one-step pairs (fewer than 10 per dimension), or
  // non-finite data.
  static absl::StatusOr<std::shared_ptr<const DynamicsModel>> Fit(
      const std::vector<LinkSequence>& fit, const std::vector<LinkSequence>& calibration,
      const MessageSchema& schema, const DynamicsOptions& options);


  const MessageSchema& schema() const { return schema_; }
  const DynamicsOptions& options() const { return options_; }
  const Eigen::MatrixXd& transition() const { return transition_; }  // F
  // The fields outside the kinematic blocks that wrap around (a heading): every difference the
  // model takes of them is the short way round, and estimates hold them in their range.
  const PeriodicFields& periodic() const { return periodic_; }
  // a - b into `out` (which may be b), periodic fields the short way round: every difference the
  // model takes of two messages or of a message and a prediction.
  void Difference(const Eigen::VectorXd& a, const Eigen::VectorXd& b, Eigen::VectorXd& out) const {
    out = a - b;
    periodic_.WrapDifference(out);
  }
  const Eigen::MatrixXd& noise() const { return noise_; }            // Q (floored)
  const Eigen::LDLT<Eigen::MatrixXd>& noise_ldlt() const { return noise_ldlt_; }
  // Of Q's velocity block (the velocity aid's gate); empty without a velocity block.
  const Eigen::LDLT<Eigen::MatrixXd>& velocity_noise_ldlt() const { return velocity_noise_ldlt_; }
  // Q split into the state's own change W and the sensor noise R (IdentifyMeasurementNoise);
  // without sensor noise R = 0 and W = Q.
  const Eigen::MatrixXd& process_noise() const { return process_; }
  const Eigen::MatrixXd& measurement_noise() const { return measurement_; }
  bool has_measurement_noise() const { return measurement_.size() > 0 && measurement_.trace() > 0; }
  // Whether the baseline ever repeated a message bit for bit (else a repeat is a replay).
  bool repeats_are_normal() const { return repeats_are_normal_; }
  double threshold() const { return threshold_; }                    // on d2
  // The change of conditions the residual levels of one receiver's links say (each link's
  // ResidualWindow level, and the receiver's own state's): 1 while their median is within
  // what the baseline's own windows showed, else how much larger the residuals are than the
  // baseline's (the ratio of upper deciles, in d2), at most options().max_condition_scale.
  // Fewer than half of the links (a compromised minority) cannot raise it above what an
  // honest link shows; with two links, the smaller. Empty: 1.
  double ConditionScale(std::vector<double> levels) const;
  // The same for a flight's first steps, from young windows' levels (the fullest holding
  // `distances` within the cap; ResidualWindow::YoungLevel): 1 when the model has no young
  // levels (fitted on too few flights, or stored before they existed).
  double YoungConditionScale(std::vector<double> levels, int distances) const;
  // The largest distance a link's window counts while `condition_scale` applies: a few times
  // the widened threshold, so that the windows follow a change of conditions as the scale grows
  // and gross outliers never count.
  double WindowCap(double condition_scale) const { return 2 * threshold_ * condition_scale; }
  double baseline_level() const { return baseline_level_; }
  double condition_trigger() const { return condition_trigger_; }
  double velocity_threshold() const { return velocity_threshold_; }
  double context_bound() const { return context_bound_; }  // 0: no first-message check
  const PlacementEvidence& placement() const { return placement_; }
  // The distance an assessment's score and trust come from: the one-step distance over the
  // condition scale, or, for a displaced sender, the placement evidence in the threshold's
  // units when that is larger.
  double EvidenceDistance(const TrackAssessment& a, double condition_scale) const;
  // Squared Mahalanobis distance of the sender's position relative to the receiver, in the frame
  // of the receiver's velocity, from its baseline distribution; -1 without context (no own
  // state, the receiver slower than 0.3 m/s, a sender the baseline did not have).
  double ContextDistance(int sender, const Eigen::VectorXd& message,
                         const Eigen::VectorXd& own) const;
  double context_threshold() const { return context_threshold_; }
  // Where the formation puts `sender` (its baseline place and relative velocity, rotated into
  // the world by the receiver's heading), as a message: the estimate of a sender with no track
  // yet. The fields the formation does not place (a clock, a heading, a battery level) are the
  // receiver's own. False without a context for that sender, an own state, or for a receiver
  // slower than 0.3 m/s.
  bool ContextEstimate(int sender, const Eigen::VectorXd& own, Eigen::VectorXd& out) const;
  // Fuses (mean, cov), a predicted state, with the sender's baseline position relative to the
  // receiver (its place in the formation, rotated into the world by the receiver's heading) as
  // a measurement of its position block with the baseline's spread. False (nothing changed)
  // without a context for that sender, an own state or a receiver moving faster than 0.3 m/s.
  bool FuseContext(int sender, const Eigen::VectorXd& own, Eigen::VectorXd& mean,
                   Eigen::MatrixXd& cov) const;
  // How much farther than one step's a prediction k steps ahead is off in normal flight (the
  // 99th percentile of its distance over the one-step one, learned from the baseline, at least
  // 1 and non-decreasing): a track that has only predicted since its last trusted message
  // divides its distance by it. The random walk of the model understates how far a sender goes
  // while it accelerates for several steps (a start from rest).
  double HorizonScale(int64_t steps) const;
  // The same for a track that velocity aid carried for k steps (AidedScale): learned by aiding
  // tracks over the baseline with its own (genuine) velocities, so sensor noise on the aiding
  // velocity, and a model that integrates it imperfectly, widen the gate by what they cost
  // instead of turning into false alarms. About 1 on a noiseless simulator.
  double AidedScale(int64_t steps) const;
  // How much farther than later ones the one-step distance is k steps after a sender's first
  // message (the 99th percentiles' ratio, at least 1): flights that start at rest jump to speed
  // in their first steps, which the steady one-step model calls impossible, and without this a
  // calibrated threshold spends most of its false-alarm budget on every flight's first second.
  // About 1 for senders already moving at their first message.
  double StartScale(int64_t age) const;

  int64_t fit_pairs() const { return fit_pairs_; }
  int64_t calibration_messages() const { return calibration_messages_; }
  // Scores as the service reports them (higher = more normal): -log(1 + d2); the threshold and
  // the spread of calibration scores in the same units.
  static double ScoreOf(double distance);
  double score_threshold() const { return ScoreOf(threshold_); }
  double score_spread() const { return score_spread_; }
  size_t MemoryBytes() const;

  // A track whose state was last reset to a message (its covariance R, or 0 without sensor
  // noise) and that has trusted every message since, one step apart, has a covariance that
  // depends on nothing but the number of those steps: every such track goes through the same
  // sequence of covariances, predictions, factorisations and gains, which the model computes
  // once. That is most of what a clean sender's message costs (the fit's calibration and
  // condition runs, the service's steady state). Entry 0 starts from the reset covariance;
  // `next` is the entry the update leads to (it may loop onto itself once the sequence
  // settles bit for bit), -1 past the stored sequence. The same operations as Assess on the
  // same inputs: a track on the sequence decides bit for bit as one that computes its own.
  struct SettledStep {
    Eigen::MatrixXd predicted;  // F P F' + W from the covariance before the step (P)
    Eigen::LDLT<Eigen::MatrixXd> innovation;  // of predicted + R
    Eigen::MatrixXd gain;                     // with sensor noise (else empty)
    Eigen::MatrixXd updated;                  // after a trusted message, with sensor noise
    int next = -1;
  };
  // Entry `index` of the settled sequence, or null past it.
  const SettledStep* settled_step(int index) const {
    return index >= 0 && index < static_cast<int>(settled_.size()) ? &settled_[index] : nullptr;
  }

  void Serialize(ByteWriter& w) const;
  static absl::StatusOr<std::shared_ptr<const DynamicsModel>> Deserialize(ByteReader& r);

 private:
  DynamicsModel() = default;
  // The stored fields, in order, by the version that added them (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  template <typename Fields, typename Self>
  static void StoredContexts(Fields& f, Self& self);
  // Checks what was read before it is used, and derives the factorisations it implies.
  absl::Status CheckStoredOptions(ByteReader& r) const;
  absl::Status CheckStoredScales(ByteReader& r) const;
  absl::Status CheckStoredContexts(ByteReader& r);
  absl::Status CheckStoredConditions(ByteReader& r) const;
  absl::Status CheckStoredMatrices(ByteReader& r);
  // Sets Q and its factorisations (schema_ must be set).
  void SetNoise(Eigen::MatrixXd q);
  // Sets settled_ from F, W and R (SettledStep).
  void DeriveSettledSteps();
  friend class DynamicsFitter;  // Fit: builds the model it returns (models/dynamics_model.cc)

  MessageSchema schema_;
  DynamicsOptions options_;
  Eigen::MatrixXd transition_;
  PeriodicFields periodic_;
  Eigen::MatrixXd noise_;
  Eigen::LDLT<Eigen::MatrixXd> noise_ldlt_;
  Eigen::LDLT<Eigen::MatrixXd> velocity_noise_ldlt_;
  Eigen::MatrixXd process_;      // W
  Eigen::MatrixXd measurement_;  // R
  bool repeats_are_normal_ = true;
  double threshold_ = 0;
  double velocity_threshold_ = 0;
  double context_bound_ = 0;
  struct SenderContext {
    int sender;
    Eigen::VectorXd mean;
    Eigen::MatrixXd covariance;
    Eigen::LDLT<Eigen::MatrixXd> ldlt;
    // The sender's velocity relative to the receiver's, in the same frame (empty: unknown).
    Eigen::VectorXd velocity_mean;
    Eigen::MatrixXd velocity_covariance;
    // Relative to the receiver along world axes (else in its heading frame).
    bool world_frame = false;
  };
  std::vector<SenderContext> contexts_;  // sorted by sender
  // The context of `sender`, or null when the baseline had none.
  const SenderContext* FindContext(int sender) const;
  double context_threshold_ = 0;
  PlacementEvidence placement_;
  std::vector<double> horizon_scale_;  // [k - 1] for k steps ahead
  std::vector<double> aided_scale_;    // [k - 1] for k aided steps
  std::vector<double> start_scale_;    // [k - 1] for k steps after the first message

  double score_spread_ = 1;
  // The upper decile of clean calibration messages' log distances, and how far above it a window's
  // level went in calibration (its upper quantile): the condition scale's reference and trigger.
  double baseline_level_ = 0;
  double condition_trigger_ = std::numeric_limits<double>::infinity();
  double condition_margin_ = 0;  // a robust spread of the windows' levels in calibration
  YoungConditionLevels young_levels_;  // of windows not yet ready
  int64_t fit_pairs_ = 0;
  int64_t calibration_messages_ = 0;
  std::vector<SettledStep> settled_;  // derived (not stored)
};

}  // namespace tif

#endif  // TIF_MODELS_DYNAMICS_MODEL_H_
