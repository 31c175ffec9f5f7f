#include "client/baseline_filters.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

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
    if (options_.continuous_process_noise) {
      qm(a, a) = q * std::pow(g, 3) / 3;
      qm(a, a + Dims) = qm(a + Dims, a) = q * g * g / 2;
      qm(a + Dims, a + Dims) = q * g;
    } else {
      qm(a, a) = q * std::pow(g, 4) / 4;
      qm(a, a + Dims) = qm(a + Dims, a) = q * std::pow(g, 3) / 2;
      qm(a + Dims, a + Dims) = q * g * g;
    }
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

absl::StatusOr<ProbeFlags> KalmanFilter::Probe(int step, const std::vector<sim::Inbox>& inboxes) {
  const auto tracks = tracks_;
  std::vector<sim::Inbox> copy = inboxes;
  const absl::Status filtered = Filter(step, copy);
  tracks_ = tracks;
  if (!filtered.ok()) return filtered;
  ProbeFlags flags(copy.size());
  for (size_t i = 0; i < copy.size(); ++i) {
    for (const sim::ReceivedMessage& m : copy[i].messages) flags[i].push_back(m.flagged);
  }
  return flags;
}

namespace {

// The message size every frame of `flights` flights of `baseline` has; INVALID_ARGUMENT when
// the baseline is empty, ragged, or its messages are not [p, v] in 2 or 3 dimensions.
absl::StatusOr<int> BaselineMessageSize(const sim::SwarmBaseline& baseline, int flights) {
  if (baseline.size() < 2 || flights < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the Kalman gate is tuned on a baseline of at least 2 drones and 1 flight; it has ",
        baseline.size(), " drones, ", flights, " flights asked for"));
  }
  int size = -1;
  for (size_t i = 0; i < baseline.size(); ++i) {
    if (static_cast<int>(baseline[i].size()) < flights) {
      return absl::InvalidArgumentError(absl::StrCat("drone ", i, " has ", baseline[i].size(),
                                                     " baseline flights, ", flights, " asked for"));
    }
    for (int e = 0; e < flights; ++e) {
      if (baseline[i][e].size() != baseline[0][e].size()) {
        return absl::InvalidArgumentError(absl::StrCat("flight ", e, " has ",
                                                       baseline[i][e].size(), " frames at drone ",
                                                       i, ", ", baseline[0][e].size(), " at 0"));
      }
      for (const Frame& f : baseline[i][e]) {
        if (f.senders.size() + 1 != baseline.size() || f.own.size() == 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              "a baseline frame of drone ", i, " has ", f.senders.size(),
              " messages and its own state ", f.own.size() > 0 ? "set" : "missing", "; the gate "
              "is tuned on complete frames of ", baseline.size() - 1, " messages"));
        }
        for (const auto& m : f.messages) {
          if (size < 0) size = static_cast<int>(m.size());
          if (m.size() != size || (size != 4 && size != 6)) {
            return absl::InvalidArgumentError(absl::StrCat(
                "the Kalman gate is tuned on messages [p, v] of 4 or 6 values; a baseline "
                "message has ", m.size()));
          }
        }
      }
    }
  }
  return size;
}

// The robust standard deviation of the noise under `values`, from the residuals of the 5-point
// local quadratic fit: 1.4826 median |r| / sqrt(18 / 35).
double NoiseFromResiduals(std::vector<double>& residuals) {
  if (residuals.empty()) return 0;
  for (double& r : residuals) r = std::abs(r);
  auto mid = residuals.begin() + residuals.size() / 2;
  std::nth_element(residuals.begin(), mid, residuals.end());
  return 1.4826 * *mid / std::sqrt(18.0 / 35.0);
}

}  // namespace

absl::StatusOr<double> KalmanRejectionRate(const sim::SwarmBaseline& baseline,
                                           const KalmanFilter::Options& options, int flights) {
  auto size = BaselineMessageSize(baseline, flights);
  if (!size.ok()) return size.status();
  const int n = static_cast<int>(baseline.size());
  KalmanFilter filter(options);
  int64_t flagged = 0, messages = 0;
  std::vector<sim::Inbox> inboxes(n);
  for (auto& inbox : inboxes) inbox.messages.resize(n);
  for (int e = 0; e < flights; ++e) {
    filter.Reset();
    for (size_t t = 0; t < baseline[0][e].size(); ++t) {
      for (int i = 0; i < n; ++i) {
        const Frame& f = baseline[i][e][t];
        inboxes[i].messages[i] = sim::ReceivedMessage{f.own};
        for (size_t k = 0; k < f.senders.size(); ++k) {
          inboxes[i].messages[f.senders[k]] = sim::ReceivedMessage{f.messages[k]};
        }
      }
      if (auto s = filter.Filter(static_cast<int>(baseline[0][e][t].step), inboxes); !s.ok()) {
        return s;
      }
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          if (j == i) continue;
          flagged += inboxes[i].messages[j].flagged ? 1 : 0;
          ++messages;
        }
      }
    }
  }
  return messages == 0 ? 0.0 : static_cast<double>(flagged) / messages;
}

namespace {

absl::Status ValidateCalibrationOptions(const KalmanCalibrationOptions& options) {
  if (!(options.budget > 0 && options.budget < 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("Kalman calibration budget ", options.budget, " (expected in (0, 1))"));
  }
  if (!(options.min_acceleration_std > 0 &&
        options.max_acceleration_std >= options.min_acceleration_std &&
        options.grid_factor > 1 && options.bisection_steps >= 0 && options.dt > 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Kalman calibration grid ", options.min_acceleration_std, "..",
        options.max_acceleration_std, " m/s^2 by x", options.grid_factor, ", ",
        options.bisection_steps, " bisection steps, dt ", options.dt,
        " (expected 0 < min <= max, factor > 1, steps >= 0, dt > 0)"));
  }
  return absl::OkStatus();
}

// Measurement noise: the residuals of the local quadratic fit, pooled over links and axes of the
// first `flights` flights, into `out`'s position and velocity deviations.
void MeasurementNoise(const sim::SwarmBaseline& baseline, int flights, int dims, double floor,
                      KalmanFilter::Options& out) {
  const int n = static_cast<int>(baseline.size());
  std::vector<double> position_residuals, velocity_residuals;
  for (int i = 0; i < n; ++i) {
    for (int e = 0; e < flights; ++e) {
      const Episode& frames = baseline[i][e];
      for (size_t k = 0; k < frames[0].senders.size(); ++k) {
        for (size_t t = 2; t + 2 < frames.size(); ++t) {
          for (int c = 0; c < 2 * dims; ++c) {
            const double r = (3 * frames[t - 2].messages[k](c) - 12 * frames[t - 1].messages[k](c) +
                              18 * frames[t].messages[k](c) - 12 * frames[t + 1].messages[k](c) +
                              3 * frames[t + 2].messages[k](c)) /
                             35.0;
            (c < dims ? position_residuals : velocity_residuals).push_back(r);
          }
        }
      }
    }
  }
  out.position_std = std::max(floor, NoiseFromResiduals(position_residuals));
  out.velocity_std = std::max(floor, NoiseFromResiduals(velocity_residuals));
}

// Process noise: the smallest level within the budget, with the discrete model first; every level
// tried goes to out.sweep. Not within budget: the continuous model's largest level, which failed
// too.
absl::Status ProcessNoise(const sim::SwarmBaseline& baseline,
                          const KalmanCalibrationOptions& options, KalmanCalibration& out) {
  double below = 0, below_rate = 0, chosen = 0, chosen_rate = 0;
  bool passed = false;
  for (const bool continuous : {false, true}) {
    auto rate_at = [&](double level) -> absl::StatusOr<double> {
      KalmanFilter::Options o = out.options;
      o.acceleration_std = level;
      o.continuous_process_noise = continuous;
      auto rate = KalmanRejectionRate(baseline, o, out.flights);
      if (rate.ok()) out.sweep.push_back({continuous, level, *rate});
      return rate;
    };
    below = below_rate = chosen = chosen_rate = 0;
    for (double level = options.min_acceleration_std;
         level <= options.max_acceleration_std * (1 + 1e-12); level *= options.grid_factor) {
      auto rate = rate_at(level);
      if (!rate.ok()) return rate.status();
      chosen = level;
      chosen_rate = *rate;
      if (*rate <= options.budget) {
        passed = true;
        break;
      }
      below = level;
      below_rate = *rate;
    }
    out.options.continuous_process_noise = continuous;
    if (!passed) continue;
    if (below > 0) {
      for (int s = 0; s < options.bisection_steps; ++s) {
        const double mid = std::sqrt(below * chosen);
        auto rate = rate_at(mid);
        if (!rate.ok()) return rate.status();
        if (*rate <= options.budget) {
          chosen = mid;
          chosen_rate = *rate;
        } else {
          below = mid;
          below_rate = *rate;
        }
      }
    }
    break;
  }
  out.within_budget = passed;
  out.options.acceleration_std = chosen;
  out.rejection_rate = chosen_rate;
  out.below_acceleration_std = passed ? below : chosen;
  out.below_rejection_rate = passed ? below_rate : chosen_rate;
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<KalmanCalibration> CalibrateKalman(const sim::SwarmBaseline& baseline,
                                                  const KalmanCalibrationOptions& options) {
  if (auto s = ValidateCalibrationOptions(options); !s.ok()) return s;
  if (baseline.empty() || baseline[0].empty()) {
    return absl::InvalidArgumentError("the Kalman gate is tuned on a baseline; it is empty");
  }
  const int n = static_cast<int>(baseline.size());
  // The first flights, up to max_messages messages (at least 2 when there are 2).
  int flights = 0;
  int64_t messages = 0;
  const int available = static_cast<int>(baseline[0].size());
  while (flights < available) {
    const int64_t more = static_cast<int64_t>(baseline[0][flights].size()) * n * (n - 1);
    if (flights >= 2 && messages + more > options.max_messages) break;
    messages += more;
    ++flights;
  }
  auto size = BaselineMessageSize(baseline, flights);
  if (!size.ok()) return size.status();
  const int dims = *size / 2;

  KalmanCalibration out;
  out.calibrated = true;
  out.budget = options.budget;
  out.flights = flights;
  out.messages = messages;
  out.options.dt = options.dt;
  MeasurementNoise(baseline, flights, dims, options.noise_floor, out.options);
  if (auto s = ProcessNoise(baseline, options, out); !s.ok()) return s;
  return out;
}

}  // namespace tif::client
