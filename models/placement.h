// Evidence beyond one step: does a sender stay where the formation puts it?
//
// Why. A lie that obeys one-step physics (a spoofed velocity bias and the position it integrates
// to, a bias that ramps within normal accelerations, an offset that has been accepted) passes
// every one-step gate: each message follows from the one before. What it cannot fake is the
// sender's place: a genuine drone's controller holds it near its slot in the formation, within
// the spread the baseline shows, while the lie walks away from it. The placement evidence
// accumulates how far beyond that spread a sender's messages sit (a one-sided CUSUM) and says the
// sender is displaced while the sum is over an alarm level set, like the one-step threshold, by
// a share of the false-alarm budget on clean calibration flights. The sum falls only while the
// messages sit back inside the slot's spread: persisting, or being self-consistent, earns nothing.
//
// The slot: per sender, the mean and covariance of its position and velocity relative to the
// receiver, in the frame its context uses (formation_frame.h), over the baseline, trimmed twice
// of its farthest 5% (the flights' starts, where drones converge from wherever they began, would
// otherwise make it wide). The velocity is in it because a genuine drone's controller answers
// its offset from the slot (displaced one way, it moves back): the joint spread says which
// velocities go with which offsets, and a lie walking steadily away from the slot shows a
// velocity that does not correct its offset well before the offset alone is large. (Models
// stored before the velocity was added keep position-only slots and decide as they did.) Distances at a sender's first steps are divided by an age scale (their 99th
// percentile at that age over the settled one, non-increasing), as the one-step test's start
// scale does. The sum: g <- min(max(0, g + min(c, kCap k) - k), alarm + kCeiling k), with k the
// settled 99th percentile of the distance: a sender inside the baseline's spread drains the sum,
// one message adds at most kCap k, and after a lie ends the sum is back under the alarm within
// kCeiling steps of genuine messages.
//
// What it assumes: the receiver's own state is true (the receiver knows where it is) and a
// formation exists (a sender's baseline positions relative to the receiver are concentrated).
// Without an own state, below kMinHeadingSpeed, or for a sender the baseline did not have, the
// sum holds (no evidence either way).
#ifndef TIF_MODELS_PLACEMENT_H_
#define TIF_MODELS_PLACEMENT_H_

#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"
#include "absl/status/status.h"
#include "models/byte_io.h"
#include "models/link_sequence.h"
#include "models/message_schema.h"
#include "models/residual_window.h"

namespace tif {

class PlacementEvidence {
 public:
  static constexpr double kCap = 5;
  static constexpr double kCeiling = 10;
  static constexpr int kAges = 100;  // steps after a sender's first message with an age scale
  // Clean calibration messages expected beyond the alarm, at least, for the evidence to be used.
  static constexpr double kMinExceedances = 20;

  // Fits the slots of `frames` ((sender, world frame) per sender with a context) on `fit`, and
  // the alarm on `calibration`: the sum's (1 - alarm_share) quantile over its clean messages.
  // Disabled (never displaced) for alarm_share <= 0, or when the baseline is too small (fewer than
  // kMinExceedances / alarm_share calibration messages with a slot: 8,000 at the defaults).
  static PlacementEvidence Fit(const MessageSchema& schema, const std::vector<LinkSequence>& fit,
                               const std::vector<LinkSequence>& calibration,
                               const std::vector<std::pair<int, bool>>& frames,
                               double alarm_share);

  bool enabled() const { return alarm_ < std::numeric_limits<double>::infinity(); }
  // The age-scaled squared Mahalanobis distance of the message's relative position and velocity
  // from the sender's slot; -1 when there is none (no slot, own state or heading).
  double Distance(const MessageSchema& schema, int sender, int64_t age,
                  const Eigen::VectorXd& message, const Eigen::VectorXd& own) const;
  // The sum after a message at `distance` (< 0: unchanged).
  double Next(double sum, double distance) const;
  bool Displaced(double sum) const { return sum > alarm_; }
  // The sum in the one-step threshold's units (threshold at the alarm), for scores.
  double Equivalent(double sum, double threshold) const {
    return enabled() && alarm_ > 0 ? threshold * sum / alarm_ : threshold * (sum > 0 ? 2 : 0);
  }
  // Changed conditions as the placement distances of one receiver's links show them (each
  // link's ResidualWindow of its distances): noisier sensors widen every slot together, which
  // the one-step condition scale may miss where the process noise dominates the one-step
  // residuals. ConditionLevels::Scale: a minority of links cannot raise it.
  double ConditionScale(std::vector<double> levels, double bound) const {
    return levels_.Scale(std::move(levels), bound);
  }
  // Distances above this do not count in a window's level (a lie or a fault, not a condition).
  double WindowCap() const { return kCap * kCap * reference_; }
  double reference() const { return reference_; }
  double alarm() const { return alarm_; }
  size_t MemoryBytes() const;

  void Serialize(ByteWriter& w) const;
  // REQUIRES: `schema` is the model's. Reads what Serialize wrote.
  static absl::StatusOr<PlacementEvidence> Deserialize(ByteReader& r, const MessageSchema& schema);

 private:
  struct Slot {
    int sender = -1;
    bool world_frame = false;
    Eigen::VectorXd mean;
    Eigen::MatrixXd covariance;
    Eigen::LDLT<Eigen::MatrixXd> ldlt;
  };
  const Slot* FindSlot(int sender) const;
  // The stored fields, in order (models/stored_format.h), and their checks after reading.
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  absl::Status CheckStored(ByteReader& r, const MessageSchema& schema);
  double AgeScale(int64_t age) const;
  // Sets age_scale_ and reference_ from (age, unscaled distance) samples.
  void FitAgeScales(std::vector<std::pair<int64_t, double>> samples);
  // The sums over `calibration` (every message but each sequence's first), and the log
  // distances and window levels that set levels_.
  struct CalibrationRun {
    std::vector<double> sums, logs, levels;
  };
  CalibrationRun RunCalibration(const MessageSchema& schema,
                                const std::vector<LinkSequence>& calibration) const;

  std::vector<Slot> slots_;  // sorted by sender
  std::vector<double> age_scale_;  // [age - 1]
  double reference_ = 0;           // k
  double alarm_ = std::numeric_limits<double>::infinity();
  ConditionLevels levels_;
};

}  // namespace tif

#endif  // TIF_MODELS_PLACEMENT_H_
