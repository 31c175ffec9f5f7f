// The comparison arms that run in-process, as inbox filters (sim/swarm_env.h):
//   OracleFilter      ground-truth labels + the same recovery as TIF: the limit of any detector
//                     with that recovery
//   MedianGateFilter  a plain post-hoc outlier filter: per (receiver, sender), a component is an
//                     outlier when it is more than `threshold` robust deviations (1.4826 MAD,
//                     floored) from the median of the last `window` received messages; an
//                     outlying message is replaced by that median
//   KalmanFilter      per (receiver, sender) constant-velocity Kalman filter on [p, v] (2D or
//                     3D, from the message size) with a chi-square innovation gate at 99.9%
//                     (4 dof: 18.47, 6 dof: 22.46); a gated message is replaced by the
//                     prediction and not used for the update. Its levels come from
//                     CalibrateKalman (below) in the evaluation: tuned on the same clean
//                     baseline as TIF, the way a user would tune their own gate
// Each marks the messages it judged untrusted (`flagged`), so detection is scored the same way
// for every arm. Reset at episode boundaries.
#ifndef TIF_CLIENT_BASELINE_FILTERS_H_
#define TIF_CLIENT_BASELINE_FILTERS_H_

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/dynamics_model.h"
#include "models/recovery.h"
#include "sim/baseline_recorder.h"
#include "sim/swarm_env.h"

namespace tif::client {

class ResettableFilter : public sim::InboxFilter {
 public:
  virtual void Reset() = 0;
};

// Which messages of a step a filter would distrust, asked without committing anything: the
// filter's state is the same after Probe as before it. The white-box adaptive attacker
// (client/adaptive_attack.h) asks it before it sends.
using ProbeFlags = std::vector<std::vector<bool>>;  // [receiver][sender]
class TrustProbe {
 public:
  virtual ~TrustProbe() = default;
  virtual absl::StatusOr<ProbeFlags> Probe(int step, const std::vector<sim::Inbox>& inboxes) = 0;
};

class OracleFilter final : public ResettableFilter {
 public:
  // With RecoveryMethod::kModel, `dynamics[i]` is receiver i's dynamics model (fitted on the
  // same baseline as the service's); its tracks are updated with the ground truth.
  OracleFilter(RecoveryMethod method, int window = 5,
               std::vector<std::shared_ptr<const DynamicsModel>> dynamics = {})
      : method_(method), window_(window), dynamics_(std::move(dynamics)) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override;
  void Reset() override {
    histories_.clear();
    tracks_.clear();
  }

 private:
  RecoveryMethod method_;
  int window_;
  std::vector<std::shared_ptr<const DynamicsModel>> dynamics_;
  std::map<std::pair<int, int>, SenderHistory> histories_;
  std::map<std::pair<int, int>, SenderTrack> tracks_;
};

class MedianGateFilter final : public ResettableFilter {
 public:
  explicit MedianGateFilter(int window = 9, double threshold = 4.0, double floor = 0.05)
      : window_(window), threshold_(threshold), floor_(floor) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override;
  void Reset() override { windows_.clear(); }

 private:
  int window_;
  double threshold_;
  double floor_;  // minimum robust deviation per component
  std::map<std::pair<int, int>, std::deque<Eigen::VectorXd>> windows_;
};

class KalmanFilter final : public ResettableFilter, public TrustProbe {
 public:
  struct Options {
    double dt = 0.1;
    double acceleration_std = 2.0;  // process noise, m/s^2
    double position_std = 0.05;     // measurement noise of a clean message
    double velocity_std = 0.1;
    double gate = 18.47;            // chi-square, 4 dof, 99.9%: messages [x, y, vx, vy]
    double gate_3d = 22.46;         // chi-square, 6 dof, 99.9%: messages [x, y, z, vx, vy, vz]
    // The white-acceleration process noise over a gap g, per axis (both textbook models):
    //   discrete (piecewise-constant acceleration): a^2 [g^4/4, g^3/2; g^3/2, g^2], rank one
    //   continuous: a^2 [g^3/3, g^2/2; g^2/2, g] (a^2 the spectral density, m^2/s^3), full rank
    // where a = acceleration_std.
    bool continuous_process_noise = false;
  };
  KalmanFilter() : KalmanFilter(Options{}) {}
  explicit KalmanFilter(const Options& options) : options_(options) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override;
  void Reset() override { tracks_.clear(); }
  // Filters a copy of the inboxes on a copy of the tracks.
  absl::StatusOr<ProbeFlags> Probe(int step, const std::vector<sim::Inbox>& inboxes) override;

 private:
  struct Track {
    Eigen::VectorXd x;
    Eigen::MatrixXd p;
    int step;
  };
  // The filter for messages of `Dims` spatial dimensions (fixed sizes: 4 or 6 states).
  template <int Dims>
  void FilterMessage(int step, int receiver, int sender, sim::ReceivedMessage& m);
  Options options_;
  std::map<std::pair<int, int>, Track> tracks_;
};

// Tuning the Kalman gate on clean baseline flights, as a user tunes their own gate:
//   1. measurement noise from the baseline's residuals: per (receiver, sender) and axis, the
//      residual of each message's position (and velocity) from the 5-point local quadratic
//      fit through it (Savitzky-Golay: (3, -12, 18, -12, 3) / 35, which cancels constant
//      acceleration in positions and constant jerk in velocities); the robust standard
//      deviation (1.4826 x median |residual|) divided by sqrt(18 / 35), floored;
//   2. the smallest white-acceleration level (`acceleration_std`) whose rejections on the
//      baseline flights, replayed as recorded, are within `budget`: a geometric grid from
//      `min_acceleration_std` by `grid_factor`, then `bisection_steps` halvings (in log
//      space) of the bracket between the last failing and the first passing level. First with
//      the discrete process noise (the fixed gate's); when no level of the grid passes, with
//      the continuous one. (The discrete model's noise is rank one per axis, along (g/2, 1);
//      a simulator whose velocity steps and whose position follows the new velocity, like
//      sim/'s, moves along (g, 1): with measurement noise as small as its baseline says, no
//      level of the discrete model is within the budget.)
// The chi-square gates stay at their 99.9% quantiles. Deterministic: no random draws.
struct KalmanCalibrationOptions {
  double budget = 0.01;  // the false-alarm budget, the same as TIF's default
  double dt = 0.1;       // the swarm's step, s
  double min_acceleration_std = 0.05;  // m/s^2
  double max_acceleration_std = 51.2;  // m/s^2
  double grid_factor = 2.0;
  int bisection_steps = 6;  // the bracket's ratio ends at grid_factor^(1/64)
  double noise_floor = 1e-3;  // m and m/s
  // The first baseline flights are used up to this many messages (at least 2 flights).
  int64_t max_messages = 1000000;
};

struct KalmanCalibration {
  bool calibrated = false;  // false: the fixed levels of KalmanFilter::Options{} (reported only)
  double budget = 0.01;
  KalmanFilter::Options options;  // what the evaluation's gate uses
  // No level of the grid was within the budget: the largest is used.
  bool within_budget = false;
  double rejection_rate = 0;  // of `options` on the calibration flights
  // The largest level tried that rejected more than the budget (0: the grid's first passed),
  // and its rate: the chosen level is the smallest passing one to within their ratio.
  double below_acceleration_std = 0;
  double below_rejection_rate = 0;
  int flights = 0;       // baseline flights used
  int64_t messages = 0;  // messages judged per level
  struct Level {
    bool continuous_process_noise = false;
    double acceleration_std = 0;
    double rejection_rate = 0;
    bool operator==(const Level&) const = default;
  };
  std::vector<Level> sweep;  // every level tried, in order
};

// The first `flights` flights of `baseline` (baseline[receiver][flight], sim::RecordBaseline)
// replayed through a KalmanFilter with `options`, every receiver at once: the share of the
// messages it flags. INVALID_ARGUMENT for an empty or ragged baseline or messages that are not
// [p, v] of 2 or 3 dimensions.
absl::StatusOr<double> KalmanRejectionRate(const sim::SwarmBaseline& baseline,
                                           const KalmanFilter::Options& options, int flights);

// Measurement noise (step 1 above) and process noise (step 2) from the clean `baseline`.
// INVALID_ARGUMENT as KalmanRejectionRate, or for a budget outside (0, 1) or a bad grid.
absl::StatusOr<KalmanCalibration> CalibrateKalman(const sim::SwarmBaseline& baseline,
                                                  const KalmanCalibrationOptions& options);

}  // namespace tif::client

#endif  // TIF_CLIENT_BASELINE_FILTERS_H_
