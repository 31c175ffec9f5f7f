// Standardisation with statistics fitted on the baseline, as scikit-learn's StandardScaler:
// z = (x - mean) / scale with scale the population standard deviation, and 1 where it is 0.
#ifndef TIF_MODELS_STANDARD_SCALER_H_
#define TIF_MODELS_STANDARD_SCALER_H_

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/byte_io.h"

namespace tif {

class StandardScaler {
 public:
  // `x` is n x d. INVALID_ARGUMENT when empty or non-finite.
  static absl::StatusOr<StandardScaler> Fit(const Eigen::MatrixXd& x);
  static StandardScaler Identity(int dimension);
  static absl::StatusOr<StandardScaler> Deserialize(ByteReader& reader);
  void Serialize(ByteWriter& writer) const;

  int dimension() const { return static_cast<int>(mean_.size()); }
  Eigen::VectorXd Transform(const Eigen::VectorXd& x) const;
  Eigen::MatrixXd TransformRows(const Eigen::MatrixXd& x) const;
  const Eigen::VectorXd& mean() const { return mean_; }
  const Eigen::VectorXd& scale() const { return scale_; }

 private:
  StandardScaler(Eigen::VectorXd mean, Eigen::VectorXd scale)
      : mean_(std::move(mean)), scale_(std::move(scale)) {}
  // The stored fields, in order (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  Eigen::VectorXd mean_;
  Eigen::VectorXd scale_;
};

}  // namespace tif

#endif  // TIF_MODELS_STANDARD_SCALER_H_
