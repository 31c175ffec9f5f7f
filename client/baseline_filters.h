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
//                     prediction and not used for the update
// Each marks the messages it judged untrusted (`flagged`), so detection is scored the same way
// for every arm. Reset at episode boundaries.
#ifndef TIF_CLIENT_BASELINE_FILTERS_H_
#define TIF_CLIENT_BASELINE_FILTERS_H_

#include <deque>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "models/dynamics_model.h"
#include "models/recovery.h"
#include "sim/swarm_env.h"

namespace tif::client {

class ResettableFilter : public sim::InboxFilter {
 public:
  virtual void Reset() = 0;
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

class KalmanFilter final : public ResettableFilter {
 public:
  struct Options {
    double dt = 0.1;
    double acceleration_std = 2.0;  // process noise, m/s^2
    double position_std = 0.05;     // measurement noise of a clean message
    double velocity_std = 0.1;
    double gate = 18.47;            // chi-square, 4 dof, 99.9%: messages [x, y, vx, vy]
    double gate_3d = 22.46;         // chi-square, 6 dof, 99.9%: messages [x, y, z, vx, vy, vz]
  };
  KalmanFilter() : KalmanFilter(Options{}) {}
  explicit KalmanFilter(const Options& options) : options_(options) {}
  absl::Status Filter(int step, std::vector<sim::Inbox>& inboxes) override;
  void Reset() override { tracks_.clear(); }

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

}  // namespace tif::client

#endif  // TIF_CLIENT_BASELINE_FILTERS_H_
