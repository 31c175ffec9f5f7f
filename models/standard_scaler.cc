#include "models/standard_scaler.h"

#include "absl/strings/str_cat.h"
#include "models/stored_format.h"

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

template <typename Fields, typename Self>
void StandardScaler::StoredFields(Fields& f, Self& self) {
  f.Field("scaler mean", self.mean_);
  f.Field("scaler scale", self.scale_);
}

void StandardScaler::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  StoredFields(f, *this);
}

absl::StatusOr<StandardScaler> StandardScaler::Deserialize(ByteReader& r) {
  StandardScaler s{Eigen::VectorXd(), Eigen::VectorXd()};
  FieldReader f(r);
  StoredFields(f, s);
  if (!f.ok()) return f.status();
  if (s.mean_.size() == 0 || s.mean_.size() != s.scale_.size() || !s.mean_.allFinite() ||
      !s.scale_.allFinite() || (s.scale_.array() <= 0).any()) {
    return r.Error(absl::StrCat("scaler with ", s.mean_.size(), " means and ", s.scale_.size(),
                                " scales is not valid"));
  }
  return s;
}

}  // namespace tif
