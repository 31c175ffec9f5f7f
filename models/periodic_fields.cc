#include "models/periodic_fields.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace tif {

namespace {

// Share of one-step changes that may stay large once wrapped: a periodic field's changes are
// small but for a few (a turn on the spot, a noisy heading at low speed).
constexpr double kLargeShare = 0.01;
constexpr double kPi = 3.14159265358979323846;

bool InKinematicBlock(const MessageSchema& schema, int index) {
  const int p = schema.spatial_dims;
  const auto in = [&](int offset) { return offset >= 0 && index >= offset && index < offset + p; };
  return in(schema.position_offset) || in(schema.velocity_offset);
}

double Wrapped(double difference, double period) {
  return difference - period * std::floor(difference / period + 0.5);
}

// The period of a field whose values cover [low, low + range]: the range stretched by one
// average gap between distinct values (the support of N evenly spread values: 256 for a counter
// 0..255), or the unit of angles it is within 1% of (2 pi, pi, 360, 180), since an angle's
// observed range falls short of a whole turn by a sampling gap.
double PeriodOf(std::vector<double> values, double range) {
  std::sort(values.begin(), values.end());
  const double distinct =
      static_cast<double>(std::unique(values.begin(), values.end()) - values.begin());
  const double period = range * distinct / std::max(1.0, distinct - 1);
  for (const double unit : {2 * kPi, kPi, 360.0, 180.0}) {
    if (std::abs(period - unit) <= 0.01 * unit) return unit;
  }
  return period;
}

// The field's period when its changes say it wraps, else 0.
double PeriodOfChanges(const Eigen::VectorXd& previous, const Eigen::VectorXd& next,
                       double& low) {
  const Eigen::Index n = previous.size();
  low = std::min(previous.minCoeff(), next.minCoeff());
  const double range = std::max(previous.maxCoeff(), next.maxCoeff()) - low;
  if (!(range > 0) || !std::isfinite(range)) return 0;
  const Eigen::VectorXd change = next - previous;
  if (!(change.cwiseAbs().array() > range / 2).any()) return 0;  // never crosses: a level
  std::vector<double> values(next.data(), next.data() + n);
  values.insert(values.end(), previous.data(), previous.data() + n);
  const double period = PeriodOf(std::move(values), range);
  Eigen::Index large = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    large += std::abs(Wrapped(change[i], period)) >= period / 4 ? 1 : 0;
  }
  return static_cast<double>(large) <= kLargeShare * static_cast<double>(n) ? period : 0;
}

}  // namespace

PeriodicFields PeriodicFields::Find(const Eigen::MatrixXd& previous, const Eigen::MatrixXd& next,
                                    const MessageSchema& schema) {
  PeriodicFields out;
  if (previous.cols() == 0 || previous.rows() != next.rows() || previous.cols() != next.cols()) {
    return out;
  }
  for (int j = 0; j < static_cast<int>(previous.rows()); ++j) {
    if (InKinematicBlock(schema, j)) continue;
    PeriodicField field;
    field.index = j;
    field.period =
        PeriodOfChanges(previous.row(j).transpose(), next.row(j).transpose(), field.low);
    if (field.period > 0) out.fields_.push_back(field);
  }
  return out;
}

void PeriodicFields::WrapDifference(Eigen::Ref<Eigen::VectorXd> difference) const {
  for (const PeriodicField& f : fields_) {
    difference[f.index] = Wrapped(difference[f.index], f.period);
  }
}

void PeriodicFields::WrapDifferences(Eigen::Ref<Eigen::MatrixXd> differences) const {
  for (const PeriodicField& f : fields_) {
    for (Eigen::Index i = 0; i < differences.cols(); ++i) {
      differences(f.index, i) = Wrapped(differences(f.index, i), f.period);
    }
  }
}

void PeriodicFields::WrapValues(Eigen::Ref<Eigen::VectorXd> message) const {
  for (const PeriodicField& f : fields_) {
    const double v = message[f.index];
    message[f.index] = v - f.period * std::floor((v - f.low) / f.period);
  }
}

absl::Status PeriodicFields::Validate(const MessageSchema& schema) const {
  for (size_t k = 0; k < fields_.size(); ++k) {
    const PeriodicField& f = fields_[k];
    if (f.index < 0 || f.index >= schema.message_size || InKinematicBlock(schema, f.index) ||
        (k > 0 && f.index <= fields_[k - 1].index)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "periodic field ", k, " has index ", f.index, ", expected increasing indices below ",
          schema.message_size, " outside the position and velocity blocks"));
    }
    if (!(f.period > 0) || !std::isfinite(f.period) || !std::isfinite(f.low)) {
      return absl::InvalidArgumentError(absl::StrCat("periodic field ", f.index, " has period ",
                                                     f.period, " from ", f.low,
                                                     ", expected a finite positive period"));
    }
  }
  return absl::OkStatus();
}

}  // namespace tif
