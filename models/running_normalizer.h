// Per-component running mean and variance (Chan et al.'s parallel Welford merge), used to
// standardise policy inputs and value targets during training and frozen at inference.
#ifndef TIF_MODELS_RUNNING_NORMALIZER_H_
#define TIF_MODELS_RUNNING_NORMALIZER_H_

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/byte_io.h"

namespace tif {

class RunningNormalizer {
 public:
  explicit RunningNormalizer(int size = 0, double clip = 10.0);

  // Each column of `batch` is one sample. REQUIRES: batch.rows() == size().
  void Update(const Eigen::MatrixXd& batch);
  // (x - mean) / sqrt(var + 1e-8), clipped to [-clip, clip]; works on vectors and batches.
  Eigen::MatrixXd Normalize(const Eigen::MatrixXd& x) const;
  Eigen::MatrixXd Denormalize(const Eigen::MatrixXd& z) const;

  int size() const { return static_cast<int>(mean_.size()); }
  const Eigen::VectorXd& mean() const { return mean_; }
  Eigen::VectorXd stddev() const;

  void Serialize(ByteWriter& writer) const;
  static absl::StatusOr<RunningNormalizer> Deserialize(ByteReader& reader);

 private:
  // The stored fields, in order (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);

  Eigen::VectorXd mean_;
  Eigen::VectorXd var_;
  double count_ = 1e-4;  // a tiny prior count keeps the first update well defined
  double clip_;
};

}  // namespace tif

#endif  // TIF_MODELS_RUNNING_NORMALIZER_H_
