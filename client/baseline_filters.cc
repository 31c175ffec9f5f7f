#include "client/baseline_filters.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "models/message_schema.h"

namespace tif::client {

absl::Status OracleFilter::Filter(int step, std::vector<sim::Inbox>& inboxes) {
  if (inboxes.empty()) return absl::OkStatus();
  // The swarm's messages are [p, v]: their size gives the dimension.
  const MessageSchema schema =
      SwarmMessageSchema(static_cast<int>(inboxes[0].messages[0].payload.size()) / 2);
  const bool model = method_ == RecoveryMethod::kModel;
  if (model && dynamics_.size() != inboxes.size()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the oracle with model recovery needs one dynamics model per drone, has ",
        dynamics_.size(), " for ", inboxes.size()));
  }
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) {
    for (int j = 0; j < static_cast<int>(inboxes[i].messages.size()); ++j) {
      if (j == i) continue;
      sim::ReceivedMessage& m = inboxes[i].messages[j];
      if (model) {
        SenderTrack& track = tracks_[{i, j}];
        const TrackAssessment a =
            track.Assess(*dynamics_[i], j, step, m.payload, inboxes[i].messages[i].payload);
        const Eigen::VectorXd received = m.payload;
        if (m.compromised) {
          m.flagged = true;
          if (a.prediction.size() > 0) m.payload = a.prediction;
        }
        track.Commit(*dynamics_[i], step, received, a, !m.compromised);
        continue;
      }
      auto [it, inserted] = histories_.try_emplace({i, j}, window_);
      if (!m.compromised) {
        it->second.AddTrusted(step, m.payload);
        continue;
      }
      m.flagged = true;
      if (auto recovered = it->second.Recover(method_, step, schema)) m.payload = *recovered;
    }
  }
  return absl::OkStatus();
}

absl::Status MedianGateFilter::Filter(int, std::vector<sim::Inbox>& inboxes) {
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) {
    for (int j = 0; j < static_cast<int>(inboxes[i].messages.size()); ++j) {
      if (j == i) continue;
      sim::ReceivedMessage& m = inboxes[i].messages[j];
      auto& window = windows_[{i, j}];
      const Eigen::VectorXd received = m.payload;
      if (static_cast<int>(window.size()) >= 3) {
        const int d = static_cast<int>(received.size());
        Eigen::VectorXd median(d);
        bool outlier = false;
        std::vector<double> column, deviation;
        for (int c = 0; c < d; ++c) {
          column.clear();
          for (const auto& w : window) column.push_back(w(c));
          std::sort(column.begin(), column.end());
          median(c) = column[column.size() / 2];
          deviation.clear();
          for (double v : column) deviation.push_back(std::abs(v - median(c)));
          std::sort(deviation.begin(), deviation.end());
          const double spread = std::max(floor_, 1.4826 * deviation[deviation.size() / 2]);
          if (std::abs(received(c) - median(c)) > threshold_ * spread) outlier = true;
        }
        if (outlier) {
          m.flagged = true;
          m.payload = median;
        }
      }
      window.push_back(received);  // the gate follows what is received, as a plain filter would
      while (static_cast<int>(window.size()) > window_) window.pop_front();
    }
  }
  return absl::OkStatus();
}

template <int Dims>
void KalmanFilter::FilterMessage(int step, int receiver, int sender, sim::ReceivedMessage& m) {
  constexpr int kStates = 2 * Dims;  // [p, v]
  using Vector = Eigen::Matrix<double, kStates, 1>;
  using Matrix = Eigen::Matrix<double, kStates, kStates>;
  const double dt = options_.dt;
  const Vector z = m.payload.head<kStates>();
  auto it = tracks_.find({receiver, sender});
  Matrix r = Matrix::Zero();
  for (int a = 0; a < Dims; ++a) {
    r(a, a) = std::pow(options_.position_std, 2);
    r(a + Dims, a + Dims) = std::pow(options_.velocity_std, 2);
  }
  if (it == tracks_.end()) {
    tracks_[{receiver, sender}] = {z, r, step};
    return;
  }
  Track& t = it->second;
  const Vector x = t.x;
  const Matrix p = t.p;
  const double g = dt * std::max(1, step - t.step);
  Matrix f = Matrix::Identity();
  for (int a = 0; a < Dims; ++a) f(a, a + Dims) = g;
  // White-acceleration process noise.
  const double q = options_.acceleration_std * options_.acceleration_std;
  Matrix qm = Matrix::Zero();
  for (int a = 0; a < Dims; ++a) {
    qm(a, a) = q * std::pow(g, 4) / 4;
    qm(a, a + Dims) = qm(a + Dims, a) = q * std::pow(g, 3) / 2;
    qm(a + Dims, a + Dims) = q * g * g;
  }
  const Vector x_pred = f * x;
  const Matrix p_pred = f * p * f.transpose() + qm;
  const Vector innovation = z - x_pred;
  const Matrix s = p_pred + r;
  const Matrix s_inv = s.inverse();
  const double d2 = innovation.dot(s_inv * innovation);
  t.step = step;
  if (d2 > (Dims == 3 ? options_.gate_3d : options_.gate)) {
    m.flagged = true;
    m.payload.head<kStates>() = x_pred;
    t.x = x_pred;
    t.p = p_pred;
    return;
  }
  const Matrix k = p_pred * s_inv;
  t.x = x_pred + k * innovation;
  t.p = (Matrix::Identity() - k) * p_pred;
}

absl::Status KalmanFilter::Filter(int step, std::vector<sim::Inbox>& inboxes) {
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) {
    for (int j = 0; j < static_cast<int>(inboxes[i].messages.size()); ++j) {
      if (j == i) continue;
      sim::ReceivedMessage& m = inboxes[i].messages[j];
      switch (m.payload.size()) {
        case 4:
          FilterMessage<2>(step, i, j, m);
          break;
        case 6:
          FilterMessage<3>(step, i, j, m);
          break;
        default:
          return absl::InvalidArgumentError(absl::StrCat(
              "the Kalman gate filters messages [p, v] of 4 or 6 values; the message from ", j,
              " to ", i, " has ", m.payload.size()));
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace tif::client
