#include "models/standard_scaler.h"

#include "absl/strings/str_cat.h"

namespace tif {

absl::StatusOr<StandardScaler> StandardScaler::Fit(const Eigen::MatrixXd& x) {
  if (x.rows() == 0 || x.cols() == 0) {
    return absl::InvalidArgumentError("cannot fit a scaler on an empty baseline");
  }
  if (!x.allFinite()) return absl::InvalidArgumentError("baseline holds NaN or Inf values");
  Eigen::VectorXd mean = x.colwise().mean().transpose();
  Eigen::VectorXd scale =
      ((x.rowwise() - mean.transpose()).array().square().colwise().mean()).sqrt().transpose();
  for (Eigen::Index i = 0; i < scale.size(); ++i) {
    if (scale(i) == 0) scale(i) = 1.0;  // constant feature: leave it centred, unscaled
  }
  return StandardScaler(std::move(mean), std::move(scale));
}

StandardScaler StandardScaler::Identity(int dimension) {
  return StandardScaler(Eigen::VectorXd::Zero(dimension), Eigen::VectorXd::Ones(dimension));
}

Eigen::VectorXd StandardScaler::Transform(const Eigen::VectorXd& x) const {
  return ((x - mean_).array() / scale_.array()).matrix();
}

Eigen::MatrixXd StandardScaler::TransformRows(const Eigen::MatrixXd& x) const {
  return ((x.rowwise() - mean_.transpose()).array().rowwise() / scale_.transpose().array())
      .matrix();
}

void StandardScaler::Serialize(ByteWriter& w) const {
  w.Vector(mean_);
  w.Vector(scale_);
}

absl::StatusOr<StandardScaler> StandardScaler::Deserialize(ByteReader& r) {
  auto mean = r.Vector();
  if (!mean.ok()) return mean.status();
  auto scale = r.Vector();
  if (!scale.ok()) return scale.status();
  if (mean->size() == 0 || mean->size() != scale->size() || !mean->allFinite() ||
      !scale->allFinite() || (scale->array() <= 0).any()) {
    return r.Error(absl::StrCat("scaler with ", mean->size(), " means and ", scale->size(),
                                " scales is not valid"));
  }
  return StandardScaler(*std::move(mean), *std::move(scale));
}

}  // namespace tif
