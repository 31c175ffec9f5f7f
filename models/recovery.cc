#include "models/recovery.h"

#include "absl/strings/str_cat.h"

namespace tif {

std::string RecoveryMethodName(RecoveryMethod m) {
  switch (m) {
    case RecoveryMethod::kHistoricalAverage:
      return "historical_average";
    case RecoveryMethod::kTrendExtrapolation:
      return "trend_extrapolation";
    case RecoveryMethod::kHoldLast:
      return "hold_last";
    case RecoveryMethod::kMotionModel:
      return "motion_model";
    case RecoveryMethod::kModel:
      return "model";
  }
  return "unknown";
}

absl::StatusOr<RecoveryMethod> RecoveryMethodByName(const std::string& name) {
  for (RecoveryMethod m : {RecoveryMethod::kHistoricalAverage, RecoveryMethod::kTrendExtrapolation,
                           RecoveryMethod::kHoldLast, RecoveryMethod::kMotionModel,
                           RecoveryMethod::kModel}) {
    if (RecoveryMethodName(m) == name) return m;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown recovery method '", name,
      "', expected historical_average, trend_extrapolation, hold_last, motion_model or model"));
}

void SenderHistory::AddTrusted(int64_t step, const Eigen::VectorXd& message) {
  trusted_.push_back({step, message});
  while (static_cast<int>(trusted_.size()) > window_) trusted_.pop_front();
}

namespace {

// `message` with each periodic field moved by whole periods to within half a period of
// `last`'s, so that an average or a trend of the history does not go the long way round.
Eigen::VectorXd NearLast(const Eigen::VectorXd& message, const Eigen::VectorXd& last,
                         const PeriodicFields* periodic) {
  if (periodic == nullptr || periodic->empty()) return message;
  Eigen::VectorXd difference = message - last;
  periodic->WrapDifference(difference);
  return last + difference;
}

// An estimate with each periodic field back in its range.
Eigen::VectorXd InRange(Eigen::VectorXd estimate, const PeriodicFields* periodic) {
  if (periodic != nullptr) periodic->WrapValues(estimate);
  return estimate;
}

}  // namespace

std::optional<Eigen::VectorXd> SenderHistory::Recover(RecoveryMethod method, int64_t step,
                                                      const MessageSchema& schema,
                                                      const PeriodicFields* periodic) const {
  if (trusted_.empty()) return std::nullopt;
  const Entry& last = trusted_.back();
  switch (method) {
    case RecoveryMethod::kHistoricalAverage: {
      Eigen::VectorXd sum = Eigen::VectorXd::Zero(last.message.size());
      for (const Entry& e : trusted_) sum += NearLast(e.message, last.message, periodic);
      return InRange(sum / static_cast<double>(trusted_.size()), periodic);
    }
    case RecoveryMethod::kTrendExtrapolation: {
      if (trusted_.size() < 2) return last.message;
      const Entry& previous = trusted_[trusted_.size() - 2];
      const double gap = static_cast<double>(std::max<int64_t>(1, last.step - previous.step));
      const double ahead = static_cast<double>(std::max<int64_t>(1, step - last.step));
      const Eigen::VectorXd trend =
          last.message - NearLast(previous.message, last.message, periodic);
      return InRange(last.message + trend * (ahead / gap), periodic);
    }
    case RecoveryMethod::kHoldLast:
      return last.message;
    case RecoveryMethod::kMotionModel: {
      Eigen::VectorXd m = last.message;
      const double elapsed = static_cast<double>(std::max<int64_t>(0, step - last.step)) * schema.dt;
      m.segment(schema.position_offset, schema.spatial_dims) +=
          elapsed * last.message.segment(schema.velocity_offset, schema.spatial_dims);
      return m;
    }
    case RecoveryMethod::kModel:
      return std::nullopt;  // the dynamics detector's track recovers, not the history
  }
  return std::nullopt;
}

}  // namespace tif
