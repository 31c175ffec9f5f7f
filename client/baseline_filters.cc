#include "client/baseline_filters.h"

#include <algorithm>
#include <cmath>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "models/message_schema.h"

namespace tif::client {

absl::Status OracleFilter::Filter(int step, std::vector<sim::Inbox>& inboxes) {
  const MessageSchema schema = SwarmMessageSchema();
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

absl::Status KalmanFilter::Filter(int step, std::vector<sim::Inbox>& inboxes) {
  const double dt = options_.dt;
  for (int i = 0; i < static_cast<int>(inboxes.size()); ++i) {
    for (int j = 0; j < static_cast<int>(inboxes[i].messages.size()); ++j) {
      if (j == i) continue;
      sim::ReceivedMessage& m = inboxes[i].messages[j];
      const Eigen::Vector4d z = m.payload.head<4>();
      auto it = tracks_.find({i, j});
      Eigen::Matrix4d r = Eigen::Matrix4d::Zero();
      r.diagonal() << std::pow(options_.position_std, 2), std::pow(options_.position_std, 2),
          std::pow(options_.velocity_std, 2), std::pow(options_.velocity_std, 2);
      if (it == tracks_.end()) {
        tracks_[{i, j}] = {z, r, step};
        continue;
      }
      Track& t = it->second;
      const double g = dt * std::max(1, step - t.step);
      Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
      f(0, 2) = f(1, 3) = g;
      // White-acceleration process noise.
      const double q = options_.acceleration_std * options_.acceleration_std;
      Eigen::Matrix4d qm = Eigen::Matrix4d::Zero();
      for (int a = 0; a < 2; ++a) {
        qm(a, a) = q * std::pow(g, 4) / 4;
        qm(a, a + 2) = qm(a + 2, a) = q * std::pow(g, 3) / 2;
        qm(a + 2, a + 2) = q * g * g;
      }
      const Eigen::Vector4d x_pred = f * t.x;
      const Eigen::Matrix4d p_pred = f * t.p * f.transpose() + qm;
      const Eigen::Vector4d innovation = z - x_pred;
      const Eigen::Matrix4d s = p_pred + r;
      const Eigen::Matrix4d s_inv = s.inverse();
      const double d2 = innovation.dot(s_inv * innovation);
      t.step = step;
      if (d2 > options_.gate) {
        m.flagged = true;
        m.payload.head<4>() = x_pred;
        t.x = x_pred;
        t.p = p_pred;
        continue;
      }
      const Eigen::Matrix4d k = p_pred * s_inv;
      t.x = x_pred + k * innovation;
      t.p = (Eigen::Matrix4d::Identity() - k) * p_pred;
    }
  }
  return absl::OkStatus();
}

}  // namespace tif::client
