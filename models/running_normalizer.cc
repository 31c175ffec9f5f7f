#include "models/running_normalizer.h"

#include "absl/strings/str_cat.h"

namespace tif {
namespace {
constexpr double kVarEpsilon = 1e-8;
}  // namespace

RunningNormalizer::RunningNormalizer(int size, double clip)
    : mean_(Eigen::VectorXd::Zero(size)), var_(Eigen::VectorXd::Ones(size)), clip_(clip) {}

void RunningNormalizer::Update(const Eigen::MatrixXd& batch) {
  const double n = static_cast<double>(batch.cols());
  if (n == 0) return;
  const Eigen::VectorXd batch_mean = batch.rowwise().mean();
  const Eigen::VectorXd batch_var =
      (batch.colwise() - batch_mean).array().square().rowwise().mean().matrix();
  const double total = count_ + n;
  const Eigen::VectorXd delta = batch_mean - mean_;
  mean_ += delta * (n / total);
  var_ = (var_ * count_ + batch_var * n + delta.cwiseAbs2() * (count_ * n / total)) / total;
  count_ = total;
}

Eigen::VectorXd RunningNormalizer::stddev() const {
  return (var_.array() + kVarEpsilon).sqrt().matrix();
}

Eigen::MatrixXd RunningNormalizer::Normalize(const Eigen::MatrixXd& x) const {
  const Eigen::VectorXd inv = stddev().cwiseInverse();
  Eigen::MatrixXd z = (x.colwise() - mean_).array().colwise() * inv.array();
  return z.cwiseMax(-clip_).cwiseMin(clip_);
}

Eigen::MatrixXd RunningNormalizer::Denormalize(const Eigen::MatrixXd& z) const {
  Eigen::MatrixXd x = z.array().colwise() * stddev().array();
  x.colwise() += mean_;
  return x;
}

void RunningNormalizer::Serialize(ByteWriter& writer) const {
  writer.Vector(mean_);
  writer.Vector(var_);
  writer.F64(count_);
  writer.F64(clip_);
}

absl::StatusOr<RunningNormalizer> RunningNormalizer::Deserialize(ByteReader& reader) {
  auto mean = reader.Vector();
  if (!mean.ok()) return mean.status();
  auto var = reader.Vector();
  if (!var.ok()) return var.status();
  auto count = reader.F64();
  if (!count.ok()) return count.status();
  auto clip = reader.F64();
  if (!clip.ok()) return clip.status();
  if (mean->size() != var->size() || !mean->allFinite() || !var->allFinite() ||
      (var->array() < 0).any() || !(*clip > 0)) {
    return reader.Error(absl::StrCat("normalizer with ", mean->size(), " means and ", var->size(),
                                     " variances is not valid"));
  }
  RunningNormalizer r(static_cast<int>(mean->size()), *clip);
  r.mean_ = *std::move(mean);
  r.var_ = *std::move(var);
  r.count_ = *count;
  return r;
}

}  // namespace tif
