#include "models/dynamics_model.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <set>

#include "Eigen/Dense"
#include "Eigen/Eigenvalues"
#include "absl/strings/str_cat.h"
#include "models/formation_frame.h"
#include "models/order_statistics.h"
#include "models/stored_format.h"

namespace tif {
namespace {

// 3: the condition scale's bound, reference and trigger at the end (earlier versions: no
// adaptation). 2: aided and start scales after the horizon scales. 1 is still read (no aided
// scales: 1 throughout).
// 4: the placement share and evidence at the end (earlier: none). 5: the young windows'
// condition levels. 6: the periodic fields (earlier: none, every field a plain number).
constexpr uint32_t kDynamicsVersion = 6;
constexpr int64_t kMaxPredictedSteps = 1000;  // longer gaps are predicted as this many steps
constexpr int kHorizon = 30;   // steps ahead the horizon, aided and start scales reach

// `steps` steps of the one-step model from `mean` (PropagateMean) and from (mean, cov).
// Scratch per thread: a fit runs millions of predictions, and products that allocate their
// result each time spent more in malloc and free than in arithmetic.
void PropagateMean(const DynamicsModel& model, int64_t steps, Eigen::VectorXd& mean) {
  thread_local Eigen::VectorXd next_mean;
  for (int64_t s = 0; s < steps; ++s) {
    next_mean.noalias() = model.transition() * mean;
    mean.swap(next_mean);
  }
}

void PropagateSteps(const DynamicsModel& model, int64_t steps, Eigen::VectorXd& mean,
                    Eigen::MatrixXd& cov) {
  const Eigen::MatrixXd& f = model.transition();
  thread_local Eigen::MatrixXd half;
  PropagateMean(model, steps, mean);
  for (int64_t s = 0; s < steps; ++s) {
    half.noalias() = f * cov;
    cov.noalias() = half * f.transpose();
    cov += model.process_noise();
  }
}

// The covariance side of a trusted message's Kalman update, from the predicted covariance `cov`
// and the factorisation of cov + R: the gain and the covariance after the update.
void KalmanCovariance(const Eigen::MatrixXd& cov, const Eigen::LDLT<Eigen::MatrixXd>& innovation,
                      Eigen::MatrixXd& gain, Eigen::MatrixXd& updated) {
  // K = P S^-1, as (S^-1 P)' (P and S are symmetric): a solve, not an inverse.
  gain = innovation.solve(cov).transpose();
  updated = cov - gain * cov;
  updated = 0.5 * (updated + updated.transpose());
}

// Entries of the settled sequence (DynamicsModel::SettledStep) at most: a baseline flight's
// length, as the fit's runs go. With sensor noise the covariance keeps shrinking (the exact
// relations of the state, such as p_t = p_{t-1} + v_t dt, are averaged over ever more
// messages), so it rarely settles bit for bit; a track past the last entry computes its own.
constexpr int kMaxSettledSteps = 200;

// How much of a big baseline the fit's track runs use. Each run is a sample of a distribution
// (a 99th percentile, a false-alarm count), and these bounds keep its sampling error small while
// a 64-drone swarm's baseline (over a million messages per receiver) stays affordable. Smaller
// baselines are used whole (the 3-drone demo's calibration and start runs; its 17,100 horizon
// starting points are sampled).
constexpr size_t kMaxHorizonWindows = 5000;       // starting points of the horizon runs
constexpr size_t kMaxStartSequences = 1000;       // sequences of the start-scale run
constexpr int64_t kMaxCalibrationMessages = 25000;  // messages of each calibration run
constexpr int64_t kMaxLevelMessages = 250000;       // of the condition levels' run (one pass)

// The indices 0..total-1 in a random order, the same for the same seed (a Fisher-Yates shuffle
// on a portable generator; the modulo's bias is negligible for these sizes).
std::vector<size_t> RandomOrder(size_t total, uint64_t seed) {
  std::vector<size_t> order(total);
  for (size_t i = 0; i < total; ++i) order[i] = i;
  std::mt19937_64 random(seed);
  for (size_t i = total; i > 1; --i) std::swap(order[i - 1], order[random() % i]);
  return order;
}

// `count` of the indices 0..total-1 drawn at random, in increasing order (all when count >= total).
// Random, not every k-th: sequences come in a period (each episode's senders in the same order),
// which a regular stride would alias with.
std::vector<size_t> SampleIndices(size_t total, size_t count) {
  std::vector<size_t> order;
  if (count >= total) {
    for (size_t i = 0; i < total; ++i) order.push_back(i);
    return order;
  }
  order = RandomOrder(total, 0x74696673616d706cULL);
  order.resize(count);
  std::sort(order.begin(), order.end());
  return order;
}

}  // namespace

double DynamicsModel::ScoreOf(double distance) { return -std::log1p(distance); }

double DynamicsModel::ConditionScale(std::vector<double> levels) const {
  const ConditionLevels fitted{baseline_level_, condition_trigger_, condition_margin_};
  return fitted.Scale(std::move(levels), options_.max_condition_scale);
}

double DynamicsModel::YoungConditionScale(std::vector<double> levels, int distances) const {
  return young_levels_.Scale(std::move(levels), distances, options_.max_condition_scale);
}

void SenderTrack::Predict(const DynamicsModel& model, int64_t step, Eigen::VectorXd& mean,
                          Eigen::MatrixXd& cov, TrackPrediction* continued) const {
  const int64_t steps = std::clamp<int64_t>(step - step_, 1, kMaxPredictedSteps);
  int64_t s = 0;
  if (continued != nullptr && continued->steps > 0 && continued->steps <= steps) {
    mean = continued->mean;
    cov = continued->cov;
    s = continued->steps;
  } else {
    mean = mean_;
    cov = cov_;
  }
  PropagateSteps(model, steps - s, mean, cov);
  if (continued != nullptr) {
    continued->steps = steps;
    continued->mean = mean;
    continued->cov = cov;
  }
}

double DynamicsModel::EvidenceDistance(const TrackAssessment& a, double condition_scale) const {
  const double one_step = a.distance / condition_scale;
  if (!a.displaced) return one_step;
  return std::max(one_step, placement_.Equivalent(a.placement, threshold_));
}

const DynamicsModel::SenderContext* DynamicsModel::FindContext(int sender) const {
  const auto it = std::lower_bound(
      contexts_.begin(), contexts_.end(), sender,
      [](const SenderContext& c, int s) { return c.sender < s; });
  return it == contexts_.end() || it->sender != sender ? nullptr : &*it;
}

bool DynamicsModel::FuseContext(int sender, const Eigen::VectorXd& own, Eigen::VectorXd& mean,
                               Eigen::MatrixXd& cov) const {
  const SenderContext* it = FindContext(sender);
  if (it == nullptr) return false;
  // Scratch per thread (see PropagateSteps): every untrusted message is fused.
  thread_local Eigen::MatrixXd to_world, spread, s_mat, solved, gain, change;
  thread_local Eigen::VectorXd where, innovation, correction;
  thread_local Eigen::LDLT<Eigen::MatrixXd> s_ldlt;
  if (!FrameToWorld(schema_, own, it->world_frame, to_world)) return false;
  const int p = schema_.spatial_dims;
  // Two measurements, one after the other: the position (where the formation puts the sender)
  // and, when known, the velocity (formation flight moves together; a stale velocity would
  // otherwise carry a long recovery off along an old heading). `where` and `spread` are set.
  auto fuse = [&](int offset) {
    s_mat = cov.block(offset, offset, p, p) + spread;
    s_ldlt.compute(s_mat);
    solved = s_ldlt.solve(cov.middleRows(offset, p));
    gain = solved.transpose();
    if (!gain.allFinite()) return false;
    innovation = where - mean.segment(offset, p);
    correction.noalias() = gain * innovation;
    mean += correction;
    change.noalias() = gain * cov.middleRows(offset, p);
    cov -= change;
    cov = 0.5 * (cov + cov.transpose());
    return true;
  };
  where = schema_.Position(own) + to_world * it->mean;
  spread = to_world * it->covariance * to_world.transpose();
  if (!fuse(schema_.position_offset)) return false;
  if (it->velocity_mean.size() == p) {
    where = schema_.Velocity(own) + to_world * it->velocity_mean;
    spread = to_world * it->velocity_covariance * to_world.transpose();
    fuse(schema_.velocity_offset);
  }
  return true;
}

bool DynamicsModel::ContextEstimate(int sender, const Eigen::VectorXd& own,
                                    Eigen::VectorXd& out) const {
  const SenderContext* it = FindContext(sender);
  if (it == nullptr || !schema_.has_kinematics()) return false;
  Eigen::MatrixXd to_world;
  if (!FrameToWorld(schema_, own, it->world_frame, to_world)) return false;
  const int p = schema_.spatial_dims;
  out = own;
  out.segment(schema_.position_offset, p) = schema_.Position(own) + to_world * it->mean;
  if (it->velocity_mean.size() == p) {
    out.segment(schema_.velocity_offset, p) = schema_.Velocity(own) + to_world * it->velocity_mean;
  }
  return out.allFinite();
}

double DynamicsModel::ContextDistance(int sender, const Eigen::VectorXd& message,
                                      const Eigen::VectorXd& own) const {
  const SenderContext* it = FindContext(sender);
  if (it == nullptr) return -1;
  thread_local Eigen::VectorXd r;  // scratch per thread (see PropagateSteps)
  if (!RelativePosition(schema_, message, own, it->world_frame, r)) return -1;
  r -= it->mean;
  return Mahalanobis(it->ldlt, r);
}

double SenderTrack::ScaledDistance(const DynamicsModel& model, int64_t step,
                                   const Eigen::LDLT<Eigen::MatrixXd>& innovation_cov,
                                   const Eigen::VectorXd& innovation) const {
  const int64_t since_trusted = trusted_step_ >= 0 ? step - trusted_step_ : 1;
  return Mahalanobis(innovation_cov, innovation) /
         (aided_since_trusted_ ? model.AidedScale(since_trusted)
                               : model.HorizonScale(since_trusted)) /
         model.StartScale(step - first_step_);
}

double SenderTrack::PredictedDistance(const DynamicsModel& model, int64_t step,
                                      const Eigen::VectorXd& message,
                                      TrackPrediction* continued) const {
  thread_local Eigen::VectorXd mean;  // scratch per thread (see Predict)
  thread_local Eigen::MatrixXd cov;
  thread_local Eigen::LDLT<Eigen::MatrixXd> innovation_cov;
  Predict(model, step, mean, cov, continued);
  model.Difference(message, mean, mean);
  innovation_cov.compute(cov + model.measurement_noise());
  return ScaledDistance(model, step, innovation_cov, mean);
}

namespace {

// A sender's first message has no track to be compared with: only the context bound judges it
// (how far from the receiver any sender was in the baseline). A rejected one is recovered as
// where the formation puts the sender: shown as received (the caller's only choice when it is
// withheld), a random value at a link's first step sends the receiver's controller after it,
// and the drone's jolt then makes every peer flag its genuine messages for many steps.
// Whether `message` passes as a sender's first message; its distance in the threshold's units.
bool PassesAsFirstMessage(const DynamicsModel& model, const Eigen::VectorXd& message,
                          const Eigen::VectorXd& own, double& distance) {
  const MessageSchema& schema = model.schema();
  if (!(model.context_bound() > 0 && own.size() > 0 && schema.has_position())) return true;
  const double d = (schema.Position(message) - schema.Position(own)).norm() / model.context_bound();
  distance = std::isfinite(d) ? model.threshold() * d * d : std::numeric_limits<double>::max();
  return d <= 1;
}

TrackAssessment AssessFirstMessage(const DynamicsModel& model, int sender,
                                   const Eigen::VectorXd& message, const Eigen::VectorXd& own,
                                   TrackAssessment a) {
  a.recoverable = false;
  a.estimate = message;
  a.trusted = PassesAsFirstMessage(model, message, own, a.distance);
  if (!a.trusted) a.recoverable = model.ContextEstimate(sender, own, a.estimate);
  if (!a.recoverable) a.estimate = message;
  return a;
}

// Moves a.prediction and a.covariance by the velocity block of the message (innovation `r`
// against the prediction `mean`, `cov`) when it passes the one-step velocity gate.
void AidWithVelocity(const DynamicsModel& model, double condition_scale,
                     const Eigen::VectorXd& mean, const Eigen::MatrixXd& cov,
                     const Eigen::VectorXd& r, TrackAssessment& a) {
  // The velocity block of an untrusted message that follows from the previous one (a
  // position-only compromise such as an offset keeps the chain; noise, replays and random
  // values break it) measures the state, so the track stays on the sender's true path. Only
  // while the track is anchored: on the sender one step before the untrusted run began and
  // aided at every step since. A track that drifted on predictions alone could be the one
  // that is off, and aiding it with true velocities would keep it off for ever.
  const MessageSchema& schema = model.schema();
  const int v = schema.velocity_offset;
  const int p = schema.spatial_dims;
  // Scratch per thread (see PropagateSteps): the fit's horizon runs aid a track at every step.
  thread_local Eigen::VectorXd r_v, correction;
  thread_local Eigen::MatrixXd s, solved, gain, change;
  thread_local Eigen::LDLT<Eigen::MatrixXd> s_ldlt;
  r_v = r.segment(v, p);
  // Gated on one step's change, however long the sender has been untrusted: the prediction's
  // own (growing) spread would let any velocity in after a long compromise.
  const double d2_v = Mahalanobis(model.velocity_noise_ldlt(), r_v);
  if (d2_v <= model.velocity_threshold() * condition_scale) {
    // A robust measurement: the farther the velocity is from the prediction, the noisier it is
    // taken to be, so a corrupted velocity that slips through barely moves the state.
    s = cov.block(v, v, p, p) + model.noise().block(v, v, p, p) * condition_scale *
                                    std::max(1.0, d2_v / (p * condition_scale));
    s_ldlt.compute(s);
    solved = s_ldlt.solve(cov.middleRows(v, p));
    gain = solved.transpose();
    correction.noalias() = gain * r_v;
    a.prediction = mean + correction;
    change.noalias() = gain * cov.middleRows(v, p);
    a.covariance = cov - change;
    a.aided = true;
  }
}

}  // namespace

void SenderTrack::AssessPlacement(const DynamicsModel& model, int sender, int64_t step,
                                  const Eigen::VectorXd& message, const Eigen::VectorXd& own,
                                  double condition_scale, double placement_scale,
                                  TrackAssessment& a) const {
  const PlacementEvidence& placement = model.placement();
  if (!placement.enabled() || sender < 0) return;
  // Only messages the one-step test trusts add to (or drain) the sum: one that fails it is
  // flagged already, and a burst of gross outliers on a link would otherwise leave the sum
  // over the alarm for the genuine messages after it. Changed conditions widen the slot as
  // they widen the one-step gate (noisier sensors make a genuine sender look farther from its
  // place), by the larger of the one-step condition scale and the placement distances' own.
  const double distance =
      a.trusted ? placement.Distance(model.schema(), sender, step - first_step_, message, own) : -1;
  a.placement_distance = distance;
  const double scale = std::max(condition_scale, placement_scale);
  a.placement = placement.Next(placement_, distance < 0 ? distance : distance / scale);
  a.displaced = placement.Displaced(a.placement);
  a.trusted = a.trusted && !a.displaced;
}

TrackAssessment SenderTrack::Assess(const DynamicsModel& model, int sender, int64_t step,
                                    const Eigen::VectorXd& message, const Eigen::VectorXd& own,
                                    TrackPrediction* continued, CommitPlan plan,
                                    double condition_scale, double placement_scale) const {
  TrackAssessment a;
  // Scratch per thread (see Predict): reused, not reallocated, message after message.
  thread_local Eigen::VectorXd mean, r;
  thread_local Eigen::MatrixXd cov;
  thread_local Eigen::LDLT<Eigen::MatrixXd> own_innovation;
  // Does the message follow from the previous one received, under the one-step model?
  bool replay = false;
  if (last_received_step_ >= 0 && last_received_step_ == step - 1) {
    replay = !model.repeats_are_normal() && message == last_received_;
    r.noalias() = model.transition() * last_received_;
    model.Difference(message, r, r);
    a.chained = !replay && Mahalanobis(model.noise_ldlt(), r) <= model.threshold() * condition_scale;
  }
  if (!initialized_) return AssessFirstMessage(model, sender, message, own, std::move(a));
  const double threshold = model.threshold() * condition_scale;
  // One step on the settled sequence: its covariance side is the model's (SettledStep).
  const DynamicsModel::SettledStep* settled =
      continued == nullptr && std::clamp<int64_t>(step - step_, 1, kMaxPredictedSteps) == 1
          ? model.settled_step(settled_)
          : nullptr;
  const Eigen::LDLT<Eigen::MatrixXd>* innovation_cov = &own_innovation;
  if (settled != nullptr) {
    mean = mean_;
    PropagateMean(model, 1, mean);
    cov = settled->predicted;
    innovation_cov = &settled->innovation;
    a.settled = settled_;
  } else {
    Predict(model, step, mean, cov, continued);
    own_innovation.compute(cov + model.measurement_noise());
  }
  model.Difference(message, mean, r);
  a.distance = replay ? std::numeric_limits<double>::max()
                      : ScaledDistance(model, step, *innovation_cov, r);
  a.trusted = a.distance <= threshold;
  AssessPlacement(model, sender, step, message, own, condition_scale, placement_scale, a);
  // What the commit will need: with kAsAssessed, only the state of the decision taken.
  const bool may_trust = plan == CommitPlan::kEither || a.trusted;
  const bool may_reject = plan == CommitPlan::kEither || !a.trusted;
  if (model.has_measurement_noise() && may_trust) {
    // The state a trusted message moves the track to: a Kalman update (without sensor noise the
    // message itself, see Commit).
    thread_local Eigen::MatrixXd own_gain;
    if (settled == nullptr) KalmanCovariance(cov, own_innovation, own_gain, a.updated_covariance);
    a.updated_mean = mean + (settled != nullptr ? settled->gain : own_gain) * r;
  }
  a.estimate = message;
  if (may_reject) AssessRejection(model, sender, step, message, own, mean, cov, r, replay,
                                  condition_scale, a);
  return a;
}

bool SenderTrack::Connects(const DynamicsModel& model, int64_t step, const Eigen::VectorXd& message,
                           double condition_scale) const {
  const int64_t since_trusted = step - trusted_step_;
  // Right after a trusted message the state is that message (locked_); later, the unaided
  // prediction Commit keeps from it.
  const Eigen::VectorXd& from_mean = locked_ ? mean_ : unaided_mean_;
  if (trusted_step_ < 0 || since_trusted > kHorizon || from_mean.size() != message.size()) {
    return false;
  }
  thread_local Eigen::VectorXd mean;
  thread_local Eigen::MatrixXd cov;
  thread_local Eigen::LDLT<Eigen::MatrixXd> innovation_cov;
  mean = from_mean;
  cov = locked_ ? cov_ : unaided_cov_;
  PropagateSteps(model, std::max<int64_t>(step - step_, 1), mean, cov);
  model.Difference(message, mean, mean);
  innovation_cov.compute(cov + model.measurement_noise());
  const double d = Mahalanobis(innovation_cov, mean) /
                   model.HorizonScale(since_trusted) / model.StartScale(step - first_step_);
  return d <= model.threshold() * condition_scale;
}

void SenderTrack::AssessRejection(const DynamicsModel& model, int sender, int64_t step,
                                  const Eigen::VectorXd& message, const Eigen::VectorXd& own,
                                  const Eigen::VectorXd& mean, const Eigen::MatrixXd& cov,
                                  const Eigen::VectorXd& r, bool replay, double condition_scale,
                                  TrackAssessment& a) const {
  a.prediction = mean;
  a.covariance = cov;
  // A displaced sender's velocity is part of the lie (a spoof's bias): it must not carry the track.
  if (model.options().velocity_aided && model.schema().has_velocity() && anchored_ && !replay &&
      !a.displaced) {
    AidWithVelocity(model, condition_scale, mean, cov, r, a);
  }
  if (!a.trusted && model.options().context_after > 0) {
    a.context_message = model.ContextDistance(sender, message, own);
    a.context_track = model.ContextDistance(sender, a.prediction, own);
  }
  // Where the formation puts the sender is a second, independent estimate of where it is: the
  // prediction of a sender untrusted for long grows wide and the formation's spread does not, so
  // the recovery stays bounded (dead reckoning alone drifts away), and a track that was wrong
  // is drawn to where a genuine sender flies, whose messages it then accepts again.
  if (model.options().context_prior) model.FuseContext(sender, own, a.prediction, a.covariance);
  if (a.trusted) return;
  a.estimate = a.prediction;
  model.periodic().WrapValues(a.estimate);
  a.connects = Connects(model, step, message, condition_scale);
}

Eigen::VectorXd SenderTrack::Predicted(const DynamicsModel& model, int64_t step) const {
  Eigen::VectorXd mean;
  Eigen::MatrixXd cov;
  Predict(model, step, mean, cov, nullptr);
  model.periodic().WrapValues(mean);
  return mean;
}

bool SenderTrack::Reacquires(const DynamicsModel& model, const TrackAssessment& a,
                             bool trusted) const {
  const int resync = model.options().resync_after;
  const int context_after = model.options().context_after;
  const bool context_says_track = context_after > 0 && consistent_untrusted_ >= context_after &&
                                  a.context_message >= 0 &&
                                  a.context_message <= model.context_threshold() &&
                                  a.context_track > model.context_threshold();
  // Self-consistency alone re-acquires only where there is no context to ask: a lie that keeps
  // its own chain (an offset, a replay, a spoof) would otherwise earn trust back by persisting.
  // Where the formation can be asked, only the formation decides (context_says_track).
  const bool without_context = a.context_message < 0 || context_after == 0;
  // Never onto a sender the placement evidence calls displaced: that is the lie's own chain.
  const bool by_context = !a.displaced &&
                          ((resync > 0 && consistent_untrusted_ >= resync && without_context) ||
                           (initialized_ && context_says_track));
  // A chain every message of which follows from the last trusted state by the one-step model
  // alone (no velocity aid, no context: nothing an untrusted message said), within the horizon
  // the scales were calibrated on, is the sender's own continuation: the aided track is what
  // went off (a replay's old velocities, a corrupted one that passed the velocity gate). A lie
  // gains nothing here it did not have at its onset, where it was judged against that same
  // state one step ahead; after kHorizon steps nothing connects.
  return by_context || (!trusted && !a.displaced && initialized_ && connected_ &&
                        context_after > 0 && consistent_untrusted_ >= context_after);
}

void SenderTrack::Commit(const DynamicsModel& model, int64_t step, const Eigen::VectorXd& message,
                         const TrackAssessment& a, bool trusted) {
  const int d = static_cast<int>(message.size());
  // Consecutive untrusted messages that follow from each other: the track may be what is wrong.
  consistent_untrusted_ = !trusted && a.chained ? consistent_untrusted_ + 1 : 0;
  // Whether every message of the current untrusted chain follows from the last trusted state.
  connected_ = !trusted && a.connects && (consistent_untrusted_ == 0 || connected_);
  placement_ = a.placement;

  last_received_ = message;
  last_received_step_ = step;
  const bool reacquire = Reacquires(model, a, trusted);
  // A trusted message becomes the state: judged against one step of its own motion, the next
  // message shows at once whether it was right.
  if (trusted || reacquire) {
    // A trusted message that follows from the one before anchors the track (its velocity may
    // then aid it through a compromise); one accepted only against the wide spread of a long
    // prediction does not, since it may be a corrupted message that got through. A sender's
    // first message (judged by context) anchors it too: context re-acquisition undoes a bad one.
    anchored_ = trusted && (a.chained || !initialized_);
    if (!initialized_) first_step_ = step;
    initialized_ = true;
    locked_ = true;
    trusted_step_ = step;
    aided_since_trusted_ = false;
    if (trusted && !reacquire && a.updated_mean.size() == d) {
      mean_ = a.updated_mean;
      const DynamicsModel::SettledStep* settled = model.settled_step(a.settled);
      cov_ = settled != nullptr ? settled->updated : a.updated_covariance;
      settled_ = settled != nullptr ? settled->next : -1;
    } else {
      mean_ = message;
      cov_ = model.has_measurement_noise() ? model.measurement_noise()
                                           : Eigen::MatrixXd::Zero(d, d);
      settled_ = 0;  // the sequence's start (SettledStep)
    }
    step_ = step;
    if (reacquire) consistent_untrusted_ = 0, connected_ = false;
    return;
  }
  if (!initialized_) return;
  // The unaided prediction starts from the trusted state the first untrusted message finds
  // (locked_: the state is still that message), and is kept only while Connects may use it.
  if (locked_) {
    unaided_mean_ = mean_;
    unaided_cov_ = cov_;
  }
  if (step - trusted_step_ <= kHorizon) {
    PropagateSteps(model, std::clamp<int64_t>(step - step_, 1, kMaxPredictedSteps), unaided_mean_,
                   unaided_cov_);
  }
  // The step right after the state was a message may break the chain (a compromise's onset).
  const bool onset = locked_;
  anchored_ = anchored_ && (a.aided || onset);
  locked_ = false;
  aided_since_trusted_ = aided_since_trusted_ || a.aided;
  settled_ = -1;
  mean_ = a.prediction;
  cov_ = a.covariance;
  step_ = step;
}

namespace {

absl::Status ValidateDynamicsOptions(const DynamicsOptions& options) {
  if (!(options.false_alarm_budget > 0 && options.false_alarm_budget <= 0.5)) {
    return absl::InvalidArgumentError(absl::StrCat("false_alarm_budget is ",
                                                   options.false_alarm_budget,
                                                   ", expected (0, 0.5]"));
  }
  if (!(options.velocity_gate_quantile > 0 && options.velocity_gate_quantile < 1)) {
    return absl::InvalidArgumentError(absl::StrCat("velocity_gate_quantile is ",
                                                   options.velocity_gate_quantile,
                                                   ", expected (0, 1)"));
  }
  if (options.resync_after < 0 || options.context_after < 0 ||
      !(options.context_quantile > 0 && options.context_quantile < 1)) {
    return absl::InvalidArgumentError(
        "resync_after and context_after must be >= 0 and context_quantile in (0, 1)");
  }
  if (!(options.placement_share >= 0 && options.placement_share < 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "placement_share is ", options.placement_share, ", expected [0, 1)"));
  }
  if (!(options.max_condition_scale >= 1 && options.max_condition_scale <= 1e6)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_condition_scale is ", options.max_condition_scale, ", expected 1 to 1e6"));
  }
  return absl::OkStatus();
}

// The baseline's one-step pairs (x = m_{t-1}, y = m_t) and the farthest any sender was from
// the receiver's own position in it.
struct BaselinePairs {
  std::vector<std::pair<const Eigen::VectorXd*, const Eigen::VectorXd*>> pairs;
  double max_context = 0;
};

absl::StatusOr<BaselinePairs> CollectPairs(const std::vector<LinkSequence>& fit,
                                           const MessageSchema& schema) {
  const int d = schema.message_size;
  BaselinePairs out;
  for (const LinkSequence& s : fit) {
    for (size_t i = 0; i < s.messages.size(); ++i) {
      if (!s.messages[i].allFinite()) {
        return absl::InvalidArgumentError("dynamics baseline holds a non-finite value");
      }
      if (i > 0 && s.steps[i] == s.steps[i - 1] + 1) {
        out.pairs.emplace_back(&s.messages[i - 1], &s.messages[i]);
      }
      if (i < s.own.size() && s.own[i] != nullptr && s.own[i]->size() == d &&
          schema.has_position()) {
        out.max_context = std::max(
            out.max_context, (schema.Position(s.messages[i]) - schema.Position(*s.own[i])).norm());
      }
    }
  }
  if (static_cast<int64_t>(out.pairs.size()) < 10 * static_cast<int64_t>(d)) {
    return absl::InvalidArgumentError(absl::StrCat("the dynamics model needs at least ", 10 * d,
                                                   " pairs of consecutive baseline messages, got ",
                                                   out.pairs.size()));
  }
  return out;
}

// The one-step model learned from the pairs: F, the fields that wrap around, the residuals
// next - F previous (a column each, in the pairs' order, periodic fields the short way round),
// their covariance Q, and whether a message ever repeated bit for bit.
struct OneStepFit {
  Eigen::MatrixXd transition;
  PeriodicFields periodic;
  Eigen::MatrixXd residuals;
  Eigen::MatrixXd noise;
  bool repeats = false;
};

OneStepFit FitOneStep(const BaselinePairs& baseline, const MessageSchema& schema) {
  const auto& pairs = baseline.pairs;
  const int d = schema.message_size;
  const bool has_v = schema.has_velocity();
  const int p = has_v ? schema.spatial_dims : 0;
  // F = I + G S: the change regressed on the previous velocity (least squares, no intercept).
  Eigen::MatrixXd f = Eigen::MatrixXd::Identity(d, d);
  const int v = schema.velocity_offset;
  const Eigen::Index n = static_cast<Eigen::Index>(pairs.size());
  // The pairs as two matrices (previous and next message in the same column): the regression and
  // the residuals are then a few matrix products instead of a million small ones.
  Eigen::MatrixXd previous(d, n), residuals(d, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    previous.col(i) = *pairs[i].first;
    residuals.col(i) = *pairs[i].second;
  }
  // Does normal operation ever repeat a message bit for bit? With any sensor noise it does not,
  // and a repeat is then a replay.
  int64_t repeats = 0;
  for (Eigen::Index i = 0; i < n; ++i) repeats += previous.col(i) == residuals.col(i) ? 1 : 0;
  PeriodicFields periodic = PeriodicFields::Find(previous, residuals, schema);
  // The changes (next - previous, periodic fields the short way round), then, once, the one-step
  // residuals next - F previous = change - G S previous: Q and the velocity gate come from them.
  residuals -= previous;
  periodic.WrapDifferences(residuals);
  if (has_v) {
    const auto u = previous.middleRows(v, p);
    Eigen::MatrixXd uu = u * u.transpose();
    uu.diagonal().array() += 1e-12 * (uu.trace() / p + 1e-12);
    const Eigen::MatrixXd g = (residuals * u.transpose()) * uu.inverse();
    f.middleCols(v, p) += g;
    residuals.noalias() -= g * u;
  }
  Eigen::MatrixXd q = residuals * residuals.transpose();
  q /= static_cast<double>(n);
  q.diagonal().array() += std::max(1e-12 * q.trace() / d, 1e-24);
  return OneStepFit{std::move(f), std::move(periodic), std::move(residuals), std::move(q),
                    repeats > 0};
}

// The velocity gate: the `quantile` of the velocity block's one-step distances.
double FitVelocityThreshold(const Eigen::MatrixXd& residuals, const MessageSchema& schema,
                            const Eigen::LDLT<Eigen::MatrixXd>& velocity_noise, double quantile) {
  const auto velocity = residuals.middleRows(schema.velocity_offset, schema.spatial_dims);
  const Eigen::MatrixXd solved = velocity_noise.solve(velocity);
  const Eigen::VectorXd d2 = velocity.cwiseProduct(solved).colwise().sum().transpose();
  std::vector<double> v_distances(d2.data(), d2.data() + d2.size());
  for (double& x : v_distances) x = Saturated(x);
  return ConformalQuantile(v_distances, 1 - quantile);
}

}  // namespace

// Fits a DynamicsModel (DynamicsModel::Fit). It builds a draft that nothing else sees, step by
// step from the baseline (the one-step model, the measurement noise, the contexts, the horizon
// scales, the placement evidence), calibrates the threshold and the condition levels by running
// tracks over the calibration sequences with the draft deciding (the draft's threshold set for
// each run, no copy of the model), and hands the draft over as the immutable model. Single use.
class DynamicsFitter {
 public:
  DynamicsFitter(const MessageSchema& schema, const DynamicsOptions& options)
      : draft_(new DynamicsModel()) {
    draft_->schema_ = schema;
    draft_->options_ = options;
  }

  // REQUIRES: the options are valid (ValidateDynamicsOptions).
  absl::StatusOr<std::shared_ptr<const DynamicsModel>> Fit(
      const std::vector<LinkSequence>& fit, const std::vector<LinkSequence>& calibration);

 private:
  using OneStepPair = std::pair<const Eigen::VectorXd*, const Eigen::VectorXd*>;
  // Sets measurement_ and process_ from the lag-one autocovariance of the residuals.
  void IdentifyMeasurementNoise(const std::vector<OneStepPair>& pairs,
                                const Eigen::MatrixXd& residuals);
  // Sets contexts_ and context_threshold_ from the fit sequences with an own state.
  void FitContexts(const std::vector<LinkSequence>& fit);
  // Sets horizon_scale_, aided_scale_ and start_scale_ from tracks over the fit sequences.
  void FitHorizonScales(const std::vector<LinkSequence>& fit);
  // Sets threshold_, score_spread_ and calibration_messages_ from tracks run over `calibration`.
  // `flights`: every baseline sequence of a known flight (the young condition levels).
  absl::Status Calibrate(const std::vector<LinkSequence>& calibration,
                         const std::vector<const LinkSequence*>& flights);
  // Tracks run over `calibration` with the draft's threshold set to `threshold`: the number
  // flagged, and `distances`; the run stops (with `distances` incomplete) as soon as more than
  // `stop_above` are flagged.
  int64_t RunCalibration(const std::vector<const LinkSequence*>& calibration, double threshold,
                         std::vector<double>& distances,
                         int64_t stop_above = std::numeric_limits<int64_t>::max());
  // Sets the condition levels (reference, trigger, margin, young levels) from windows run over
  // every one of `flights` (and the calibration sequences of no known flight), the reference
  // from the distances of the `calibration` sample.
  void FitConditionLevels(const std::vector<const LinkSequence*>& calibration,
                          const std::vector<const LinkSequence*>& flights);

  std::shared_ptr<DynamicsModel> draft_;
};

absl::StatusOr<std::shared_ptr<const DynamicsModel>> DynamicsModel::Fit(
    const std::vector<LinkSequence>& fit, const std::vector<LinkSequence>& calibration,
    const MessageSchema& schema, const DynamicsOptions& options) {
  if (auto s = ValidateDynamicsOptions(options); !s.ok()) return s;
  return DynamicsFitter(schema, options).Fit(fit, calibration);
}

absl::StatusOr<std::shared_ptr<const DynamicsModel>> DynamicsFitter::Fit(
    const std::vector<LinkSequence>& fit, const std::vector<LinkSequence>& calibration) {
  DynamicsModel& m = *draft_;
  const MessageSchema& schema = m.schema_;
  const DynamicsOptions& options = m.options_;
  auto baseline = CollectPairs(fit, schema);
  if (!baseline.ok()) return baseline.status();
  m.fit_pairs_ = static_cast<int64_t>(baseline->pairs.size());
  m.context_bound_ = 1.25 * baseline->max_context;
  OneStepFit one_step = FitOneStep(*baseline, schema);
  m.transition_ = one_step.transition;
  m.periodic_ = std::move(one_step.periodic);
  m.SetNoise(one_step.noise);
  IdentifyMeasurementNoise(baseline->pairs, one_step.residuals);
  m.DeriveSettledSteps();
  m.repeats_are_normal_ = one_step.repeats;
  if (schema.has_velocity()) {
    m.velocity_threshold_ = FitVelocityThreshold(
        one_step.residuals, schema, m.velocity_noise_ldlt(), options.velocity_gate_quantile);
  }
  FitContexts(fit);
  FitHorizonScales(fit);
  std::vector<std::pair<int, bool>> frames;
  for (const DynamicsModel::SenderContext& c : m.contexts_) {
    frames.emplace_back(c.sender, c.world_frame);
  }
  m.placement_ = PlacementEvidence::Fit(schema, fit, calibration, frames,
                                        options.placement_share * options.false_alarm_budget);
  // Every sequence of a known flight, for what needs one statistic per flight.
  std::vector<const LinkSequence*> flights;
  for (const auto* part : {&fit, &calibration}) {
    for (const LinkSequence& s : *part) {
      if (s.flight >= 0) flights.push_back(&s);
    }
  }
  if (auto s = Calibrate(calibration.empty() ? fit : calibration, flights); !s.ok()) return s;
  return std::shared_ptr<const DynamicsModel>(std::move(draft_));
}

void DynamicsModel::SetNoise(Eigen::MatrixXd q) {
  noise_ = std::move(q);
  noise_ldlt_ = noise_.ldlt();
  if (schema_.has_velocity()) {
    const int v = schema_.velocity_offset, p = schema_.spatial_dims;
    velocity_noise_ldlt_ = Eigen::MatrixXd(noise_.block(v, v, p, p)).ldlt();
  }
}

void DynamicsModel::DeriveSettledSteps() {
  settled_.clear();
  const int d = schema_.message_size;
  const Eigen::MatrixXd reset =
      has_measurement_noise() ? measurement_ : Eigen::MatrixXd::Zero(d, d);
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(d);
  // The covariance before entry i: the reset one, then each entry's update.
  auto before = [&](size_t i) -> const Eigen::MatrixXd& {
    return i == 0 ? reset : settled_[i - 1].updated;
  };
  while (static_cast<int>(settled_.size()) < kMaxSettledSteps) {
    const size_t i = settled_.size();
    SettledStep& s = settled_.emplace_back();
    s.predicted = before(i);
    PropagateSteps(*this, 1, mean, s.predicted);
    s.innovation.compute(s.predicted + measurement_);
    // Without sensor noise a trusted message resets the track (Commit): one entry.
    if (!has_measurement_noise()) return;
    KalmanCovariance(s.predicted, s.innovation, s.gain, s.updated);
    if (s.updated == before(i)) {  // settled bit for bit: the entry leads to itself
      s.next = static_cast<int>(i);
      return;
    }
    if (i + 1 < static_cast<size_t>(kMaxSettledSteps)) s.next = static_cast<int>(i + 1);
  }
}

namespace {

double ScaleAt(const std::vector<double>& scales, int64_t steps) {
  if (scales.empty() || steps < 1) return 1;
  return scales[std::min<size_t>(static_cast<size_t>(steps), scales.size()) - 1];
}

}  // namespace

double DynamicsModel::HorizonScale(int64_t steps) const { return ScaleAt(horizon_scale_, steps); }
double DynamicsModel::AidedScale(int64_t steps) const { return ScaleAt(aided_scale_, steps); }
double DynamicsModel::StartScale(int64_t age) const { return ScaleAt(start_scale_, age); }

namespace {

constexpr size_t kStride = 3;  // steps between the horizon runs' starting points

// Distances by steps ahead ([k - 1] for k) and the one-step distances past kHorizon steps.
struct HorizonDistances {
  std::vector<std::vector<double>> predicted = std::vector<std::vector<double>>(kHorizon);
  std::vector<std::vector<double>> aided = std::vector<std::vector<double>>(kHorizon);
  std::vector<std::vector<double>> started = std::vector<std::vector<double>>(kHorizon);
  std::vector<double> settled;
};

// The one-step distances of fresh flights, every message trusted from the first on, by the
// message's age (started) or past kHorizon (settled).
void CollectStartDistances(const DynamicsModel& model, const std::vector<LinkSequence>& fit,
                           HorizonDistances& out) {
  const Eigen::VectorXd no_own;
  for (const size_t index : SampleIndices(fit.size(), kMaxStartSequences)) {
    const LinkSequence& s = fit[index];
    SenderTrack track;
    for (size_t i = 0; i < s.messages.size(); ++i) {
      // (The threshold is infinite here: every message is trusted, as the plan says.)
      const TrackAssessment a = track.Assess(model, s.sender, s.steps[i], s.messages[i], no_own,
                                             nullptr, CommitPlan::kAsAssessed);
      if (i > 0 && s.steps[i] == s.steps[i - 1] + 1) {
        const int64_t age = s.steps[i] - s.steps[0];
        (age <= kHorizon ? out.started[age - 1] : out.settled).push_back(a.distance);
      }
      track.Commit(model, s.steps[i], s.messages[i], a, true);
    }
  }
}

// From starting points of the baseline, the k-step prediction's distance to where the sender
// went: predicting only (predicted), and with every message in between untrusted but aiding the
// track, as it does through an offset (aided).
void CollectHorizonDistances(const DynamicsModel& model, const std::vector<LinkSequence>& fit,
                             HorizonDistances& out) {
  // The starting points: every kStride-th step of every sequence with kHorizon steps after it.
  std::vector<std::pair<size_t, size_t>> windows;  // (sequence, first message)
  for (size_t index = 0; index < fit.size(); ++index) {
    const LinkSequence& s = fit[index];
    for (size_t t = 0; t + kHorizon < s.messages.size(); t += kStride) {
      if (s.steps[t + kHorizon] == s.steps[t] + kHorizon) windows.emplace_back(index, t);
    }
  }
  const Eigen::VectorXd no_own;
  for (const size_t w : SampleIndices(windows.size(), kMaxHorizonWindows)) {
    const LinkSequence& s = fit[windows[w].first];
    const size_t t = windows[w].second;
    SenderTrack pure, carried;
    const TrackAssessment first = pure.Assess(model, s.sender, s.steps[t], s.messages[t], no_own);
    pure.Commit(model, s.steps[t], s.messages[t], first, true);
    carried.Commit(model, s.steps[t], s.messages[t], first, true);
    // The pure track never commits again: each prediction continues from the one before
    // (k steps, not 1 + 2 + ... + k, of matrix products).
    TrackPrediction ahead;
    for (int k = 1; k <= kHorizon; ++k) {
      const int64_t step = s.steps[t + k];
      const Eigen::VectorXd& message = s.messages[t + k];
      out.predicted[k - 1].push_back(pure.PredictedDistance(model, step, message, &ahead));
      const TrackAssessment a = carried.Assess(model, s.sender, step, message, no_own);
      out.aided[k - 1].push_back(a.distance);
      carried.Commit(model, step, message, a, false);
    }
  }
}

// The 99th percentile of each horizon's distances over the one-step one, non-decreasing, at
// least 1; 1 at one step.
std::vector<double> MonotoneScales(const std::vector<std::vector<double>>& distances,
                                   double one_step) {
  std::vector<double> out;
  double previous = 1;
  for (int k = 0; k < kHorizon; ++k) {
    const double scale = std::max(previous, ConformalQuantile(distances[k], 0.01) / one_step);
    out.push_back(std::isfinite(scale) ? scale : previous);
    previous = out.back();
  }
  out[0] = 1;
  return out;
}

// The first steps' 99th percentiles over the settled one (at least 1), then 1; empty when
// there are too few settled distances.
std::vector<double> StartScales(const HorizonDistances& d) {
  std::vector<double> out;
  if (d.settled.size() < 100) return out;
  const double steady = ConformalQuantile(d.settled, 0.01);
  if (!(steady > 0 && std::isfinite(steady))) return out;
  for (int k = 0; k < kHorizon; ++k) {
    const std::vector<double>& started = d.started[k];
    // Few flights (under 99) give no conformal 99th percentile: their largest then.
    double upper = ConformalQuantile(started, 0.01);
    if (!std::isfinite(upper) && !started.empty()) {
      upper = *std::max_element(started.begin(), started.end());
    }
    const double scale = started.empty() ? 1 : upper / steady;
    out.push_back(std::isfinite(scale) ? std::max(1.0, scale) : 1.0);
  }
  // Past the last learned age the flight has settled.
  out.push_back(1);
  return out;
}

}  // namespace

namespace {

// The symmetric part of m with negative eigenvalues set to zero.
Eigen::MatrixXd PositivePart(const Eigen::MatrixXd& m) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(0.5 * (m + m.transpose()));
  const Eigen::VectorXd values = eigen.eigenvalues().cwiseMax(0.0);
  return eigen.eigenvectors() * values.asDiagonal() * eigen.eigenvectors().transpose();
}

}  // namespace

namespace {

// Whole sequences (a track runs through its sender's flight), drawn at random until
// kMaxCalibrationMessages: each of the bisection's runs goes over all of them.
std::vector<const LinkSequence*> CalibrationSample(const std::vector<LinkSequence>& all) {
  std::vector<const LinkSequence*> calibration;
  int64_t total = 0;
  for (const LinkSequence& s : all) total += static_cast<int64_t>(s.messages.size());
  if (total <= kMaxCalibrationMessages) {
    for (const LinkSequence& s : all) calibration.push_back(&s);
    return calibration;
  }
  std::vector<size_t> order = RandomOrder(all.size(), 0x63616c6962726174ULL);
  int64_t taken = 0;
  size_t count = 0;
  while (count < order.size() && taken < kMaxCalibrationMessages) {
    taken += static_cast<int64_t>(all[order[count++]].messages.size());
  }
  order.resize(count);
  std::sort(order.begin(), order.end());
  for (const size_t i : order) calibration.push_back(&all[i]);
  return calibration;
}

// A robust spread of the scores of `distances` (1.4826 median absolute deviations, at least
// 1e-6): the trust's scale around the threshold.
double ScoreSpread(const std::vector<double>& distances) {
  std::vector<double> scores(distances.size());
  for (size_t i = 0; i < distances.size(); ++i) scores[i] = DynamicsModel::ScoreOf(distances[i]);
  const double median = Median(scores);
  for (double& s : scores) s = std::abs(s - median);
  return std::max(1e-6, 1.4826 * Median(scores));
}

// The smallest k in [0, count) with within_budget(k), assuming it holds from some k on (a
// bisection); count - 1 when it does not hold even there. REQUIRES: count > 0.
size_t SmallestWithinBudget(size_t count, const std::function<bool(size_t)>& within_budget) {
  size_t lo = 0, hi = count - 1;
  if (!within_budget(hi)) return hi;
  while (lo < hi) {
    const size_t mid = lo + (hi - lo) / 2;
    if (within_budget(mid)) {
      hi = mid;
    } else {
      lo = mid + 1;
    }
  }
  return hi;
}

}  // namespace

void DynamicsFitter::IdentifyMeasurementNoise(const std::vector<OneStepPair>& pairs,
                                              const Eigen::MatrixXd& residuals) {
  DynamicsModel& m = *draft_;
  // Messages m = s + n of a state s_t = F s_{t-1} + w_t: the one-step residual
  // e_t = m_t - F m_{t-1} = w_t + n_t - F n_{t-1} has E[e_t e_{t-1}'] = -F R when w and n are
  // white, so R = -F^-1 E[e_t e_{t-1}'] (its positive part) and W = Q - R - F R F'.
  const int d = m.schema_.message_size;
  // Successive residuals: pair i follows pair i - 1 when the message between them is the same.
  Eigen::MatrixXd lag1 = Eigen::MatrixXd::Zero(d, d);
  int64_t count = 0;
  for (size_t i = 1; i < pairs.size(); ++i) {
    if (pairs[i].first != pairs[i - 1].second) continue;
    const Eigen::Index at = static_cast<Eigen::Index>(i);
    lag1.noalias() += residuals.col(at) * residuals.col(at - 1).transpose();
    ++count;
  }
  m.measurement_ = Eigen::MatrixXd::Zero(d, d);
  m.process_ = m.noise_;
  if (count < 10 * d) return;
  lag1 /= static_cast<double>(count);
  const Eigen::MatrixXd r = PositivePart(-m.transition_.inverse() * lag1);
  // Below a millionth of the residual's variance the noise is rounding, not a sensor.
  if (!(r.trace() > 1e-6 * m.noise_.trace())) return;
  m.measurement_ = r;
  m.process_ = PositivePart(m.noise_ - r - m.transition_ * r * m.transition_.transpose());
  m.process_.diagonal().array() += std::max(1e-12 * m.noise_.trace() / d, 1e-24);
}

void DynamicsFitter::FitContexts(const std::vector<LinkSequence>& fit) {
  DynamicsModel& m = *draft_;
  // Both frames: a formation that turns with its heading (a V behind a leader) is tight in the
  // receiver's heading frame, one that keeps its axes (a grid over a field) in the world's.
  // Each sender keeps the frame in which its baseline positions spread least.
  // Per frame ([world]) and sender, the samples one after the other (SampleColumns).
  const int p = m.schema_.spatial_dims;
  std::map<int, std::vector<double>> samples[2], velocities[2];
  Eigen::VectorXd r, rv;
  for (const LinkSequence& s : fit) {
    if (s.sender < 0) continue;
    for (size_t i = 0; i < s.messages.size() && i < s.own.size(); ++i) {
      if (s.own[i] == nullptr) continue;
      for (int world = 0; world < 2; ++world) {
        if (!RelativePosition(m.schema_, s.messages[i], *s.own[i], world == 1, r)) continue;
        AppendSample(r, samples[world][s.sender]);
        if (RelativeVelocity(m.schema_, s.messages[i], *s.own[i], world == 1, rv)) {
          AppendSample(rv, velocities[world][s.sender]);
        }
      }
    }
  }
  std::vector<double> distances;
  for (const auto& [sender, heading_samples] : samples[0]) {
    if (static_cast<int>(heading_samples.size()) < 10 * p * p) continue;
    DynamicsModel::SenderContext context;
    context.sender = sender;
    SampleMoments heading = FlooredMoments(SampleColumns(heading_samples, p));
    context.mean = std::move(heading.mean);
    context.covariance = std::move(heading.covariance);
    SampleMoments world = FlooredMoments(SampleColumns(samples[1][sender], p));
    context.world_frame = world.covariance.determinant() < context.covariance.determinant();
    if (context.world_frame) {
      context.mean = std::move(world.mean);
      context.covariance = std::move(world.covariance);
    }
    const auto rs = SampleColumns(samples[context.world_frame ? 1 : 0][sender], p);
    context.ldlt = context.covariance.ldlt();
    if (const auto& vs = velocities[context.world_frame ? 1 : 0][sender];
        static_cast<int>(vs.size()) >= 10 * p * p) {
      SampleMoments velocity = FlooredMoments(SampleColumns(vs, p));
      context.velocity_mean = std::move(velocity.mean);
      context.velocity_covariance = std::move(velocity.covariance);
    }
    for (Eigen::Index k = 0; k < rs.cols(); ++k) {
      r = rs.col(k) - context.mean;
      distances.push_back(Mahalanobis(context.ldlt, r));
    }
    m.contexts_.push_back(std::move(context));
  }
  m.context_threshold_ =
      distances.empty() ? 0 : ConformalQuantile(distances, 1 - m.options_.context_quantile);
}

void DynamicsFitter::FitHorizonScales(const std::vector<LinkSequence>& fit) {
  DynamicsModel& m = *draft_;
  m.horizon_scale_.clear();
  m.aided_scale_.clear();
  m.start_scale_.clear();
  m.threshold_ = std::numeric_limits<double>::infinity();
  HorizonDistances distances;
  CollectStartDistances(m, fit, distances);
  CollectHorizonDistances(m, fit, distances);
  if (distances.predicted[0].size() < 100) return;
  const double one_step = ConformalQuantile(distances.predicted[0], 0.01);
  if (!(one_step > 0) || !std::isfinite(one_step)) return;
  m.horizon_scale_ = MonotoneScales(distances.predicted, one_step);
  m.aided_scale_ = MonotoneScales(distances.aided, one_step);
  m.start_scale_ = StartScales(distances);
}

namespace {

// Runs one link's track as it runs in service (`m`'s threshold deciding, the receiver's own
// state as context), calling `judged(i, assessment)` for every message judged against the
// track (a first message is judged by context instead) before the track commits it. Stops, and
// returns false, as soon as `judged` returns false.
template <typename Judged>
bool RunServiceTrack(const DynamicsModel& m, const LinkSequence& s, Judged judged) {
  const Eigen::VectorXd no_own;
  SenderTrack track;
  for (size_t i = 0; i < s.messages.size(); ++i) {
    const Eigen::VectorXd& own = i < s.own.size() && s.own[i] != nullptr ? *s.own[i] : no_own;
    const bool first = !track.initialized();
    const TrackAssessment a = track.Assess(m, s.sender, s.steps[i], s.messages[i], own, nullptr,
                                           CommitPlan::kAsAssessed);
    if (!first && !judged(i, a)) return false;
    track.Commit(m, s.steps[i], s.messages[i], a, a.trusted);
  }
  return true;
}

}  // namespace

// Runs the tracks over `calibration` with `threshold` deciding; the distances of every message
// judged against a track (first messages are judged by context instead) and how many were flagged.
int64_t DynamicsFitter::RunCalibration(const std::vector<const LinkSequence*>& calibration,
                                       double threshold, std::vector<double>& distances,
                                       int64_t stop_above) {
  DynamicsModel& m = *draft_;
  m.threshold_ = threshold;
  distances.clear();
  int64_t flagged = 0;
  for (const LinkSequence* sequence : calibration) {
    const bool finished = RunServiceTrack(m, *sequence, [&](size_t, const TrackAssessment& a) {
      distances.push_back(a.distance);
      flagged += a.trusted ? 0 : 1;
      return flagged <= stop_above;
    });
    if (!finished) break;
  }
  return flagged;
}

absl::Status DynamicsFitter::Calibrate(const std::vector<LinkSequence>& all,
                                       const std::vector<const LinkSequence*>& flights) {
  DynamicsModel& m = *draft_;
  const std::vector<const LinkSequence*> calibration = CalibrationSample(all);
  // Candidates: the distances with every message trusted. Decisions change what later messages
  // are compared with, so each candidate is judged by running the tracks with it in the loop;
  // the threshold is the smallest candidate whose run flags at most the budget, with the
  // split-conformal correction: (flagged + 1) / (n + 1) <= budget.
  std::vector<double> distances;
  RunCalibration(calibration, std::numeric_limits<double>::infinity(), distances);
  const double budget = m.options_.false_alarm_budget;
  const int64_t n = static_cast<int64_t>(distances.size());
  if (n == 0 || (n + 1) * budget < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "calibration has ", n, " messages with an earlier one of the same sender, too few for a "
        "false-alarm budget of ", budget, " (need at least ",
        static_cast<int64_t>(std::ceil(1 / budget)), ")"));
  }
  std::vector<double> candidates = distances;
  std::sort(candidates.begin(), candidates.end());
  auto within = [&](int64_t flagged) {
    return static_cast<double>(flagged + 1) <= budget * static_cast<double>(n + 1);
  };
  int64_t most_flagged = 0;  // the largest count within the budget
  while (within(most_flagged + 1)) ++most_flagged;
  // A run that has flagged more than that has failed: it stops there (most runs of the
  // bisection below the boundary fail within their first sequences). The run flags fewer
  // messages as the threshold rises (not strictly: a decision changes the references), so a
  // bisection finds the boundary.
  m.threshold_ = candidates[SmallestWithinBudget(candidates.size(), [&](size_t k) {
    return within(RunCalibration(calibration, candidates[k], distances, most_flagged));
  })];
  RunCalibration(calibration, m.threshold_, distances);
  m.calibration_messages_ = static_cast<int64_t>(distances.size());
  FitConditionLevels(calibration, flights);
  m.score_spread_ = ScoreSpread(distances);
  return absl::OkStatus();
}

namespace {

// Per calibration flight, per step, the levels the condition scale reads (each window's before
// that step's message).
using FlightLevels = std::map<int, std::map<int64_t, std::vector<double>>>;

// A young window's level at one step of a flight, and how many distances it holds.
struct YoungStepLevels {
  std::vector<double> levels;
  int distances = 0;  // the most among them (as the service reads them)
};
// Per flight: the young windows' levels by step, and the first step at which some window of
// the flight was ready (from then on the young ones do not count).
struct FlightYoungLevels {
  std::map<int64_t, YoungStepLevels> steps;
  int64_t first_ready = std::numeric_limits<int64_t>::max();
};

// Runs one link's track as in service (the draft's threshold deciding) with its window, adding
// the window's levels to `at` by step and, when `logs` is given, the log distances to it.
void RunLevelWindow(const DynamicsModel& m, const LinkSequence& s,
                    std::map<int64_t, std::vector<double>>& at, std::vector<double>* logs) {
  ResidualWindow window;
  RunServiceTrack(m, s, [&](size_t i, const TrackAssessment& a) {
    // The level the scale reads at this step is the window's before this message.
    if (const auto level = window.Level(m.WindowCap(1))) at[s.steps[i]].push_back(*level);
    window.Add(a.distance);
    if (logs != nullptr) logs->push_back(std::log(std::clamp(a.distance, 1e-300, 1e300)));
    return true;
  });
}

// The same for the first steps of the link, until its window is ready: its young levels.
void RunYoungWindow(const DynamicsModel& m, const LinkSequence& s, FlightYoungLevels& flight) {
  ResidualWindow window;
  RunServiceTrack(m, s, [&](size_t i, const TrackAssessment& a) {
    if (window.Level(m.WindowCap(1))) {
      flight.first_ready = std::min(flight.first_ready, s.steps[i]);
      return false;
    }
    if (const auto young = window.YoungLevel(m.WindowCap(1))) {
      YoungStepLevels& step = flight.steps[s.steps[i]];
      step.levels.push_back(young->level);
      step.distances = std::max(step.distances, young->distances);
    }
    window.Add(a.distance);
    return true;
  });
}

double StatisticWithOneLinkLost(int64_t step, std::vector<double> at) {
  if (at.size() >= 2) {
    at[step % static_cast<int64_t>(at.size())] = std::numeric_limits<double>::infinity();
  }
  return ConditionLevels::Statistic(std::move(at));
}

// With one link of the receiver's compromised (its level as high as it likes) the statistic
// is that of the others: the trigger is set on it, so that one compromised sender makes the
// gates widen no more often than the budget of the trigger says (a larger minority cannot
// lift the statistic above an honest link's level either).
std::vector<double> StatisticsWithOneLinkLost(const FlightLevels& flights) {
  std::vector<double> levels;
  for (const auto& [flight, steps] : flights) {
    for (const auto& [step, at] : steps) levels.push_back(StatisticWithOneLinkLost(step, at));
  }
  return levels;
}

// The young statistics by the fewest distances, at the steps before any window of the flight
// was ready (as in service).
std::array<std::vector<double>, YoungConditionLevels::kSizes> YoungStatistics(
    const std::map<int, FlightYoungLevels>& flights) {
  std::array<std::vector<double>, YoungConditionLevels::kSizes> out;
  for (const auto& [id, flight] : flights) {
    for (const auto& [step, at] : flight.steps) {
      if (step >= flight.first_ready) break;
      out[at.distances - 1].push_back(StatisticWithOneLinkLost(step, at.levels));
    }
  }
  return out;
}

// Each flight's own states (the receiver's), as a sequence its own track runs over.
std::map<int, LinkSequence> OwnSequences(const std::vector<const LinkSequence*>& sequences,
                                         int& unknown_flight) {
  std::map<int, std::map<int64_t, const Eigen::VectorXd*>> own_states;
  for (const LinkSequence* sequence : sequences) {
    const int flight = sequence->flight >= 0 ? sequence->flight : unknown_flight--;
    for (size_t i = 0; i < sequence->messages.size(); ++i) {
      if (i < sequence->own.size() && sequence->own[i] != nullptr &&
          sequence->own[i]->size() > 0) {
        own_states[flight].emplace(sequence->steps[i], sequence->own[i]);
      }
    }
  }
  std::map<int, LinkSequence> out;
  for (const auto& [flight, states] : own_states) {
    LinkSequence& own = out[flight];
    for (const auto& [step, state] : states) {
      own.steps.push_back(step);
      own.messages.push_back(*state);
    }
  }
  return out;
}

}  // namespace

namespace {

// The sequences the condition levels run over: the calibration sample's flights (their
// distances are the reference) and its sequences of no known flight, then whole flights of
// `flights` drawn at random until kMaxLevelMessages.
std::vector<const LinkSequence*> LevelRuns(const std::vector<const LinkSequence*>& calibration,
                                           const std::vector<const LinkSequence*>& flights) {
  std::map<int, std::vector<const LinkSequence*>> by_flight;
  for (const LinkSequence* s : flights) by_flight[s->flight].push_back(s);
  std::vector<const LinkSequence*> runs;
  std::set<int> chosen;
  int64_t taken = 0;
  const auto take = [&](int flight) {
    if (!chosen.insert(flight).second) return;
    for (const LinkSequence* s : by_flight[flight]) taken += static_cast<int64_t>(s->messages.size());
  };
  for (const LinkSequence* s : calibration) {
    if (s->flight >= 0) {
      take(s->flight);
    } else {
      runs.push_back(s);  // a flight of its own
      taken += static_cast<int64_t>(s->messages.size());
    }
  }
  std::vector<int> ids;
  for (const auto& [flight, sequences] : by_flight) ids.push_back(flight);
  for (const size_t i : RandomOrder(ids.size(), 0x6c6576656c73ULL)) {
    if (taken >= kMaxLevelMessages) break;
    take(ids[i]);
  }
  for (const int flight : chosen) {
    for (const LinkSequence* s : by_flight[flight]) runs.push_back(s);
  }
  return runs;
}

}  // namespace

void DynamicsFitter::FitConditionLevels(const std::vector<const LinkSequence*>& calibration,
                                        const std::vector<const LinkSequence*>& flights) {
  DynamicsModel& m = *draft_;
  // The tracks as they run in service (the calibrated threshold deciding), each link's window
  // over its flight, and the receiver's own. In service the scale reads the Statistic of all of
  // a receiver's windows at each step, so the trigger is set on that same statistic, step by
  // step over each baseline flight. The links of one flight move together (the whole swarm
  // turns, speeds up) and so does their median: a trigger set on single windows, which wander
  // much more than the median does, let a change that every link shows pass unadapted.
  // The statistics come from every baseline flight (up to kMaxLevelMessages), not only the
  // calibration sample: they are correlated over a window's 96 steps, so their 99.5th
  // percentile is set by the one or two flights with the longest excursion, and with 20
  // calibration flights one receiver of five got a trigger three times the others'. Most of
  // those flights were fitted on, which biases the trigger slightly low (their residuals are
  // in-sample). The reference is the calibration sample's distances.
  const std::set<const LinkSequence*> sample(calibration.begin(), calibration.end());
  const std::vector<const LinkSequence*> runs = LevelRuns(calibration, flights);
  std::vector<double> logs;
  FlightLevels by_flight;  // flight -> step -> levels
  int unknown_flight = -2;  // a sequence of an unknown flight is a flight of its own
  for (const LinkSequence* sequence : runs) {
    const int flight = sequence->flight >= 0 ? sequence->flight : unknown_flight--;
    RunLevelWindow(m, *sequence, by_flight[flight], sample.count(sequence) > 0 ? &logs : nullptr);
  }
  unknown_flight = -2;
  // The receiver's own states, as its own track sees them in service (no context of its own).
  for (const auto& [flight, own] : OwnSequences(runs, unknown_flight)) {
    RunLevelWindow(m, own, by_flight[flight], nullptr);
  }
  std::vector<double> levels = StatisticsWithOneLinkLost(by_flight);
  if (logs.size() < 100 || levels.size() < 100) return;
  const ConditionLevels fitted = ConditionLevels::Fit(std::move(logs), levels);
  m.baseline_level_ = fitted.reference;
  m.condition_trigger_ = fitted.trigger;
  m.condition_margin_ = fitted.margin;
  // A flight has one young statistic of each size: they too come from every baseline flight.
  std::map<int, FlightYoungLevels> young;
  for (const LinkSequence* sequence : flights) RunYoungWindow(m, *sequence, young[sequence->flight]);
  for (const auto& [flight, own] : OwnSequences(flights, unknown_flight)) {
    RunYoungWindow(m, own, young[flight]);
  }
  m.young_levels_ = YoungConditionLevels::Fit(fitted, levels, YoungStatistics(young));
}

size_t DynamicsModel::MemoryBytes() const {
  // Every matrix the model holds (the factorisations keep one of their own) and the scales.
  // An LDLT holds its factor, D and the transpositions (counted as doubles: an upper bound).
  const auto ldlt = [](const Eigen::LDLT<Eigen::MatrixXd>& f) { return f.rows() * (f.rows() + 2); };
  Eigen::Index doubles = transition_.size() + noise_.size() + process_.size() +
                         measurement_.size() + ldlt(noise_ldlt_) + ldlt(velocity_noise_ldlt_);
  for (const SenderContext& c : contexts_) {
    doubles += c.mean.size() + c.covariance.size() + ldlt(c.ldlt) + c.velocity_mean.size() +
               c.velocity_covariance.size();
  }
  for (const SettledStep& s : settled_) {
    doubles += s.predicted.size() + ldlt(s.innovation) + s.gain.size() + s.updated.size();
  }
  const size_t scales = horizon_scale_.size() + aided_scale_.size() + start_scale_.size();
  return sizeof(*this) + placement_.MemoryBytes() + contexts_.size() * sizeof(SenderContext) +
         settled_.size() * sizeof(SettledStep) +
         periodic_.fields().size() * sizeof(PeriodicField) +
         sizeof(double) * (static_cast<size_t>(doubles) + scales);
}

template <typename Fields, typename Self>
void DynamicsModel::StoredFields(Fields& f, Self& self) {
  // Version 2 added the aided and start scales, 3 the condition levels, the context prior and
  // the velocity contexts, 4 the placement evidence, 5 the young windows' condition levels, 6
  // the periodic fields.
  f.Version("dynamics model", kDynamicsVersion, 1);
  f.Part("dynamics schema", self.schema_);
  f.Field("false-alarm budget", self.options_.false_alarm_budget);
  f.Field("velocity gate quantile", self.options_.velocity_gate_quantile);
  f.Field("velocity aided", self.options_.velocity_aided);
  f.Field("resync after", self.options_.resync_after);
  f.Field("transition", self.transition_);
  f.Field("noise", self.noise_);
  f.Field("process noise", self.process_);
  f.Field("measurement noise", self.measurement_);
  f.Field("repeats are normal", self.repeats_are_normal_);
  f.Field("threshold", self.threshold_);
  f.Field("velocity threshold", self.velocity_threshold_);
  f.Field("context bound", self.context_bound_);
  f.Field("score spread", self.score_spread_);
  f.Field("fit pairs", self.fit_pairs_);
  f.Field("calibration messages", self.calibration_messages_);
  f.Field("context after", self.options_.context_after);
  f.Field("context quantile", self.options_.context_quantile);
  f.Field("context threshold", self.context_threshold_);
  f.Field("horizon scales", self.horizon_scale_);
  if (f.version() >= 2) {
    f.Field("aided scales", self.aided_scale_);
    f.Field("start scales", self.start_scale_);
  }
  StoredContexts(f, self);
  if (f.version() >= 4) {
    f.Field("placement share", self.options_.placement_share);
    f.Part("placement evidence", self.placement_,
           [&self](ByteReader& r) { return PlacementEvidence::Deserialize(r, self.schema_); });
  }
  if (f.version() >= 5) {
    for (auto& shift : self.young_levels_.shift) f.Field("young condition shift", shift);
    f.Field("young condition reference", self.young_levels_.levels.reference);
    f.Field("young condition trigger", self.young_levels_.levels.trigger);
    f.Field("young condition margin", self.young_levels_.levels.margin);
  }
  if (f.version() >= 6) PeriodicFields::StoredFields(f, self.periodic_);
}

template <typename Fields, typename Self>
void DynamicsModel::StoredContexts(Fields& f, Self& self) {
  f.Sequence("sender contexts", self.contexts_, 4096, [&f](auto& c) {
    f.Field("context sender", c.sender);
    f.Field("context mean", c.mean);
    f.Field("context covariance", c.covariance);
  });
  if (f.version() < 3) return;
  f.Field("max condition scale", self.options_.max_condition_scale);
  f.Field("baseline level", self.baseline_level_);
  f.Field("condition trigger", self.condition_trigger_);
  f.Field("condition margin", self.condition_margin_);
  f.Field("context prior", self.options_.context_prior);
  f.ForEach(self.contexts_, [&f](auto& c) {
    f.Field("context world frame", c.world_frame);
    f.Field("context velocity mean", c.velocity_mean);
    f.Field("context velocity covariance", c.velocity_covariance);
  });
}

void DynamicsModel::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  StoredFields(f, *this);
}

absl::Status DynamicsModel::CheckStoredOptions(ByteReader& r) const {
  const DynamicsOptions& o = options_;
  if (!(o.false_alarm_budget > 0 && o.false_alarm_budget <= 0.5) || o.resync_after > 1000000) {
    return r.Error("dynamics model fields are out of range");
  }
  if (o.context_after > 1000000 || !(context_threshold_ >= 0) ||
      !std::isfinite(context_threshold_)) {
    return r.Error("dynamics context fields are out of range");
  }
  if (!(o.placement_share >= 0 && o.placement_share < 1)) {
    return r.Error("dynamics placement share is malformed or out of range");
  }
  if (!(threshold_ >= 0) || !(velocity_threshold_ >= 0) || !(context_bound_ >= 0) ||
      !(score_spread_ > 0) || !std::isfinite(context_bound_) || !std::isfinite(score_spread_)) {
    return r.Error("dynamics model fields are out of range");
  }
  return absl::OkStatus();
}

absl::Status DynamicsModel::CheckStoredScales(ByteReader& r) const {
  const auto in_range = [](const std::vector<double>& scales) {
    return scales.size() <= 10000 && std::all_of(scales.begin(), scales.end(), [](double s) {
             return std::isfinite(s) && s >= 1;
           });
  };
  if (!in_range(horizon_scale_)) return r.Error("dynamics horizon scales are out of range");
  if (!in_range(aided_scale_)) return r.Error("dynamics aided scales are out of range");
  if (!in_range(start_scale_)) return r.Error("dynamics start scales are out of range");
  return absl::OkStatus();
}

absl::Status DynamicsModel::CheckStoredContexts(ByteReader& r) {
  const int p = schema_.spatial_dims;
  for (size_t k = 0; k < contexts_.size(); ++k) {
    SenderContext& c = contexts_[k];
    if (c.mean.size() != p || c.covariance.rows() != p || c.covariance.cols() != p ||
        !c.mean.allFinite() || !c.covariance.allFinite() ||
        (k > 0 && c.sender <= contexts_[k - 1].sender)) {
      return r.Error("dynamics sender context is malformed");
    }
    c.ldlt = c.covariance.ldlt();
    if (c.ldlt.info() != Eigen::Success || !(c.ldlt.vectorD().array() > 0).all()) {
      return r.Error("dynamics sender context covariance is not positive definite");
    }
    const Eigen::VectorXd& vm = c.velocity_mean;
    const Eigen::MatrixXd& vc = c.velocity_covariance;
    const bool known = vm.size() == p && vc.rows() == p && vc.cols() == p;
    const bool empty = vm.size() == 0 && vc.size() == 0;
    if ((!known && !empty) || !vm.allFinite() || !vc.allFinite() ||
        (known && vc.llt().info() != Eigen::Success)) {
      return r.Error("dynamics sender velocity context is malformed");
    }
  }
  return absl::OkStatus();
}

absl::Status DynamicsModel::CheckStoredConditions(ByteReader& r) const {
  const double bound = options_.max_condition_scale;
  if (!(bound >= 1 && bound <= 1e6) || !std::isfinite(baseline_level_) ||
      !(condition_trigger_ >= 0) || !(condition_margin_ >= 0 && condition_margin_ < 100)) {
    return r.Error("dynamics condition levels are out of range");
  }
  const YoungConditionLevels& young = young_levels_;
  if (!std::all_of(young.shift.begin(), young.shift.end(),
                   [](double s) { return std::abs(s) < 100; }) ||
      !std::isfinite(young.levels.reference) || !(young.levels.trigger >= 0) ||
      !(young.levels.margin >= 0 && young.levels.margin < 100)) {
    return r.Error("dynamics young condition levels are out of range");
  }
  // Young levels are fitted only beside ready ones, about the same reference.
  const double unset = ConditionLevels().trigger;
  if (young.levels.trigger < unset &&
      (!(condition_trigger_ < unset) || young.levels.reference != baseline_level_)) {
    return r.Error("dynamics young condition levels do not match the ready ones");
  }
  return absl::OkStatus();
}

absl::Status DynamicsModel::CheckStoredMatrices(ByteReader& r) {
  const int d = schema_.message_size;
  for (const Eigen::MatrixXd* m : {&transition_, &noise_, &process_, &measurement_}) {
    if (m->rows() != d || m->cols() != d || !m->allFinite()) {
      return r.Error("dynamics model fields are out of range");
    }
  }
  if (noise_.llt().info() != Eigen::Success) {
    return r.Error("dynamics noise is not positive definite");
  }
  SetNoise(std::move(noise_));
  if (process_.llt().info() != Eigen::Success) {
    return r.Error("dynamics process noise is not positive definite");
  }
  DeriveSettledSteps();
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const DynamicsModel>> DynamicsModel::Deserialize(ByteReader& r) {
  auto model = std::shared_ptr<DynamicsModel>(new DynamicsModel());
  // What a model fitted before a field existed behaves as: no condition adaptation (version
  // 1 and 2), no placement evidence (before 4), no young condition levels (before 5: the
  // default YoungConditionLevels never adapts).
  model->options_.max_condition_scale = 1;
  model->options_.context_prior = false;
  model->options_.placement_share = 0;
  FieldReader f(r);
  StoredFields(f, *model);
  if (!f.ok()) return f.status();
  if (auto s = model->CheckStoredOptions(r); !s.ok()) return s;
  if (auto s = model->CheckStoredScales(r); !s.ok()) return s;
  if (auto s = model->CheckStoredConditions(r); !s.ok()) return s;
  if (auto s = model->CheckStoredContexts(r); !s.ok()) return s;
  if (auto s = model->CheckStoredMatrices(r); !s.ok()) return s;
  if (auto s = model->periodic_.Validate(model->schema_); !s.ok()) return r.Error(s.message());
  return std::shared_ptr<const DynamicsModel>(std::move(model));
}

}  // namespace tif
