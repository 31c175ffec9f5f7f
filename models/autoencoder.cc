#include "models/autoencoder.h"

#include <algorithm>
#include <numeric>
#include <random>

#include "absl/strings/str_cat.h"
#include "models/percentile.h"
#include "models/stored_format.h"

namespace tif {

absl::StatusOr<std::unique_ptr<Autoencoder>> Autoencoder::Fit(const Eigen::MatrixXd& x,
                                                              const AutoencoderOptions& o) {
  if (o.epochs < 1 || o.batch_size < 1 || !(o.learning_rate > 0)) {
    return absl::InvalidArgumentError("autoencoder needs epochs >= 1, batch_size >= 1, lr > 0");
  }
  if (auto s = ValidateContamination(o.contamination); !s.ok()) return s;
  if (x.rows() < 2 || x.cols() < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("baseline has ", x.rows(), " vectors, the autoencoder needs at least 2"));
  }
  if (!x.allFinite()) return absl::InvalidArgumentError("baseline holds NaN or Inf values");
  const int d = static_cast<int>(x.cols());
  const int n = static_cast<int>(x.rows());
  std::vector<int> hidden = o.hidden_sizes;
  if (hidden.empty()) hidden = {std::max(8, 2 * d), std::max(2, d / 2), std::max(8, 2 * d)};
  auto net = Mlp::Create({d, hidden, d, Activation::kTanh, 5.0 / 3.0, 1.0}, o.seed);
  if (!net.ok()) return net.status();
  std::unique_ptr<Autoencoder> ae(new Autoencoder(*std::move(net)));

  const Eigen::MatrixXd data = x.transpose();  // d x n
  Adam adam(ae->network_.num_parameters(), {.learning_rate = o.learning_rate, .epsilon = 1e-8});
  std::mt19937_64 rng(o.seed ^ 0xA5A5A5A5ull);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  Eigen::VectorXd params = ae->network_.GetParameters();
  MlpCache cache;
  const int batch = std::min(o.batch_size, n);
  Eigen::MatrixXd xb(d, batch);
  for (int epoch = 0; epoch < o.epochs; ++epoch) {
    std::shuffle(order.begin(), order.end(), rng);
    double epoch_loss = 0;
    for (int start = 0; start + batch <= n; start += batch) {
      for (int b = 0; b < batch; ++b) xb.col(b) = data.col(order[start + b]);
      const Eigen::MatrixXd y = ae->network_.Forward(xb, &cache);
      const Eigen::MatrixXd diff = y - xb;
      epoch_loss += diff.squaredNorm() / (static_cast<double>(d) * batch);
      // d/dy of mean over the batch of the per-sample mean squared error.
      const Eigen::MatrixXd grad = (2.0 / (static_cast<double>(d) * batch)) * diff;
      adam.Step(ae->network_.Backward(cache, grad), params);
      ae->network_.SetParameters(params);
    }
    ae->final_loss_ = epoch_loss / std::max(1, n / batch);
  }
  Eigen::VectorXd scores(n);
  const Eigen::MatrixXd reconstructed = ae->network_.Forward(data);
  scores = -(reconstructed - data).colwise().squaredNorm().transpose() / d;
  ae->offset_ = Percentile(scores, 100.0 * o.contamination);
  return ae;
}

double Autoencoder::ReconstructionError(const Eigen::VectorXd& x) const {
  return (network_.Predict(x) - x).squaredNorm() / x.size();
}

double Autoencoder::ScoreSample(const Eigen::VectorXd& x) const { return -ReconstructionError(x); }

size_t Autoencoder::MemoryBytes() const {
  return sizeof(*this) + sizeof(double) * network_.num_parameters();
}

template <typename Fields, typename Self>
void Autoencoder::StoredFields(Fields& f, Self& self) {
  f.Field("autoencoder offset", self.offset);
  f.Field("autoencoder final loss", self.final_loss);
  f.Part("autoencoder network", self.network);
}

void Autoencoder::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  f.Field("detector kind", kind(), DetectorKind::kAutoencoder);
  const Stored stored{offset_, final_loss_, network_};
  StoredFields(f, stored);
}

absl::StatusOr<std::unique_ptr<Autoencoder>> Autoencoder::Deserialize(ByteReader& r) {
  Stored s;
  FieldReader f(r);
  StoredFields(f, s);
  if (!f.ok()) return f.status();
  const Mlp& net = *s.network;
  if (net.input_size() != net.output_size() || !std::isfinite(s.offset)) {
    return r.Error(absl::StrCat("autoencoder maps ", net.input_size(), " inputs to ",
                                net.output_size(), " outputs"));
  }
  std::unique_ptr<Autoencoder> ae(new Autoencoder(*std::move(s.network)));
  ae->offset_ = s.offset;
  ae->final_loss_ = s.final_loss;
  return ae;
}

}  // namespace tif
