#include "models/running_normalizer.h"

#include "absl/strings/str_cat.h"
#include "models/stored_format.h"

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

template <typename Fields, typename Self>
void RunningNormalizer::StoredFields(Fields& f, Self& self) {
  f.Field("normalizer mean", self.mean_);
  f.Field("normalizer variance", self.var_);
  f.Field("normalizer count", self.count_);
  f.Field("normalizer clip", self.clip_);
}

void RunningNormalizer::Serialize(ByteWriter& writer) const {
  FieldWriter f(writer);
  StoredFields(f, *this);
}

absl::StatusOr<RunningNormalizer> RunningNormalizer::Deserialize(ByteReader& reader) {
  RunningNormalizer n;
  FieldReader f(reader);
  StoredFields(f, n);
  if (!f.ok()) return f.status();
  if (n.mean_.size() != n.var_.size() || !n.mean_.allFinite() || !n.var_.allFinite() ||
      (n.var_.array() < 0).any() || !(n.clip_ > 0)) {
    return reader.Error(absl::StrCat("normalizer with ", n.mean_.size(), " means and ",
                                     n.var_.size(), " variances is not valid"));
  }
  return n;
}

}  // namespace tif
