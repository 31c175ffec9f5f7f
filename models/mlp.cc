#include "models/mlp.h"

#include <cmath>
#include <random>

#include "Eigen/QR"
#include "absl/strings/str_cat.h"
#include "models/stored_format.h"

namespace tif {
namespace {

// Orthogonal matrix (rows x cols) scaled by `gain`: Q of the QR decomposition of a Gaussian
// matrix, sign-corrected so the distribution is uniform (Saxe et al., 2013).
Eigen::MatrixXd Orthogonal(int rows, int cols, double gain, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const int big = std::max(rows, cols);
  const int small = std::min(rows, cols);
  Eigen::MatrixXd a(big, small);
  for (int j = 0; j < small; ++j)
    for (int i = 0; i < big; ++i) a(i, j) = normal(rng);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(big, small);
  const Eigen::MatrixXd r = qr.matrixQR().topLeftCorner(small, small);
  for (int j = 0; j < small; ++j) {
    if (r(j, j) < 0) q.col(j) = -q.col(j);
  }
  Eigen::MatrixXd w = (rows >= cols) ? q : Eigen::MatrixXd(q.transpose());
  return gain * w;
}

}  // namespace

absl::StatusOr<Mlp> Mlp::Create(const MlpOptions& options, uint64_t seed) {
  if (options.input_size <= 0 || options.output_size <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("MLP sizes must be positive, got input ",
                                                   options.input_size, " and output ",
                                                   options.output_size));
  }
  for (int h : options.hidden_sizes) {
    if (h <= 0) return absl::InvalidArgumentError(absl::StrCat("hidden size ", h, " is not positive"));
  }
  std::mt19937_64 rng(seed);
  std::vector<int> sizes = {options.input_size};
  sizes.insert(sizes.end(), options.hidden_sizes.begin(), options.hidden_sizes.end());
  sizes.push_back(options.output_size);
  std::vector<Eigen::MatrixXd> weights;
  std::vector<Eigen::VectorXd> biases;
  for (size_t l = 0; l + 1 < sizes.size(); ++l) {
    const bool last = l + 2 == sizes.size();
    weights.push_back(
        Orthogonal(sizes[l + 1], sizes[l], last ? options.output_gain : options.hidden_gain, rng));
    biases.push_back(Eigen::VectorXd::Zero(sizes[l + 1]));
  }
  return Mlp(std::move(weights), std::move(biases), options.hidden_activation);
}

void Mlp::ApplyActivation(int layer, Eigen::MatrixXd& z) const {
  if (layer + 1 == num_layers()) return;  // linear output
  switch (hidden_activation_) {
    case Activation::kTanh:
      z = z.array().tanh().matrix();
      break;
    case Activation::kRelu:
      z = z.cwiseMax(0.0);
      break;
    case Activation::kIdentity:
      break;
  }
}

Eigen::MatrixXd Mlp::Forward(const Eigen::MatrixXd& x) const {
  Eigen::MatrixXd h = x;
  for (int l = 0; l < num_layers(); ++l) {
    Eigen::MatrixXd z = weights_[l] * h;
    z.colwise() += biases_[l];
    ApplyActivation(l, z);
    h = std::move(z);
  }
  return h;
}

Eigen::MatrixXd Mlp::Forward(const Eigen::MatrixXd& x, MlpCache* cache) const {
  cache->layer_inputs.resize(num_layers());
  cache->layer_outputs.resize(num_layers());
  Eigen::MatrixXd h = x;
  for (int l = 0; l < num_layers(); ++l) {
    cache->layer_inputs[l] = h;
    Eigen::MatrixXd z = weights_[l] * h;
    z.colwise() += biases_[l];
    ApplyActivation(l, z);
    cache->layer_outputs[l] = z;
    h = std::move(z);
  }
  return h;
}

Eigen::VectorXd Mlp::Predict(const Eigen::VectorXd& x) const {
  Eigen::VectorXd h = x;
  for (int l = 0; l < num_layers(); ++l) {
    Eigen::VectorXd z = weights_[l] * h + biases_[l];
    if (l + 1 < num_layers()) {
      if (hidden_activation_ == Activation::kTanh) {
        z = z.array().tanh().matrix();
      } else if (hidden_activation_ == Activation::kRelu) {
        z = z.cwiseMax(0.0);
      }
    }
    h = std::move(z);
  }
  return h;
}

Eigen::VectorXd Mlp::Backward(const MlpCache& cache, const Eigen::MatrixXd& grad_output,
                              Eigen::MatrixXd* grad_input) const {
  Eigen::VectorXd grad(num_parameters());
  // Offsets of each layer's block in the flat vector.
  std::vector<int> offsets(num_layers());
  int offset = 0;
  for (int l = 0; l < num_layers(); ++l) {
    offsets[l] = offset;
    offset += static_cast<int>(weights_[l].size() + biases_[l].size());
  }
  Eigen::MatrixXd delta = grad_output;  // dLoss / d(post-activation output) of layer l
  for (int l = num_layers() - 1; l >= 0; --l) {
    if (l + 1 < num_layers()) {
      const Eigen::MatrixXd& y = cache.layer_outputs[l];
      if (hidden_activation_ == Activation::kTanh) {
        delta = (delta.array() * (1.0 - y.array().square())).matrix();
      } else if (hidden_activation_ == Activation::kRelu) {
        delta = (delta.array() * (y.array() > 0.0).cast<double>()).matrix();
      }
    }
    const Eigen::Index w_size = weights_[l].size();
    Eigen::Map<Eigen::MatrixXd>(grad.data() + offsets[l], weights_[l].rows(), weights_[l].cols()) =
        delta * cache.layer_inputs[l].transpose();
    grad.segment(offsets[l] + w_size, biases_[l].size()) = delta.rowwise().sum();
    if (l > 0 || grad_input != nullptr) {
      Eigen::MatrixXd next = weights_[l].transpose() * delta;
      delta = std::move(next);
    }
  }
  if (grad_input != nullptr) *grad_input = std::move(delta);
  return grad;
}

int Mlp::num_parameters() const {
  int n = 0;
  for (int l = 0; l < num_layers(); ++l) n += static_cast<int>(weights_[l].size() + biases_[l].size());
  return n;
}

Eigen::VectorXd Mlp::GetParameters() const {
  Eigen::VectorXd p(num_parameters());
  int offset = 0;
  for (int l = 0; l < num_layers(); ++l) {
    p.segment(offset, weights_[l].size()) =
        Eigen::Map<const Eigen::VectorXd>(weights_[l].data(), weights_[l].size());
    offset += static_cast<int>(weights_[l].size());
    p.segment(offset, biases_[l].size()) = biases_[l];
    offset += static_cast<int>(biases_[l].size());
  }
  return p;
}

void Mlp::SetParameters(const Eigen::VectorXd& params) {
  int offset = 0;
  for (int l = 0; l < num_layers(); ++l) {
    Eigen::Map<Eigen::VectorXd>(weights_[l].data(), weights_[l].size()) =
        params.segment(offset, weights_[l].size());
    offset += static_cast<int>(weights_[l].size());
    biases_[l] = params.segment(offset, biases_[l].size());
    offset += static_cast<int>(biases_[l].size());
  }
}

template <typename Fields, typename Self>
void Mlp::StoredFields(Fields& f, Self& self) {
  f.Field("hidden activation", self.hidden_activation_, Activation::kIdentity);
  size_t layers = self.weights_.size();
  f.Count("layer count", layers, 64);
  if constexpr (Fields::kReading) {
    self.weights_.resize(layers);
    self.biases_.resize(layers);
  }
  for (size_t l = 0; l < layers && f.ok(); ++l) {
    f.Field("layer weights", self.weights_[l]);
    f.Field("layer biases", self.biases_[l]);
  }
}

void Mlp::Serialize(ByteWriter& writer) const {
  FieldWriter f(writer);
  StoredFields(f, *this);
}

absl::Status Mlp::CheckLayers(ByteReader& reader) const {
  if (weights_.empty()) return reader.Error("layer count 0 is outside 1..64");
  for (size_t l = 0; l < weights_.size(); ++l) {
    const Eigen::MatrixXd& w = weights_[l];
    const Eigen::VectorXd& b = biases_[l];
    if (w.rows() == 0 || w.cols() == 0 || b.size() != w.rows()) {
      return reader.Error(absl::StrCat("layer ", l, " has weights ", w.rows(), " x ", w.cols(),
                                       " and ", b.size(), " biases"));
    }
    if (l > 0 && w.cols() != weights_[l - 1].rows()) {
      return reader.Error(absl::StrCat("layer ", l, " takes ", w.cols(), " inputs but layer ",
                                       l - 1, " gives ", weights_[l - 1].rows()));
    }
    if (!w.allFinite() || !b.allFinite()) {
      return reader.Error(absl::StrCat("layer ", l, " holds non-finite parameters"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Mlp> Mlp::Deserialize(ByteReader& reader) {
  Mlp mlp({}, {}, Activation::kTanh);
  FieldReader f(reader);
  StoredFields(f, mlp);
  if (!f.ok()) return f.status();
  if (auto s = mlp.CheckLayers(reader); !s.ok()) return s;
  return mlp;
}

Adam::Adam(int num_parameters, const AdamOptions& options)
    : options_(options),
      m_(Eigen::VectorXd::Zero(num_parameters)),
      v_(Eigen::VectorXd::Zero(num_parameters)) {}

double Adam::Step(const Eigen::VectorXd& grad, Eigen::VectorXd& params) {
  const double norm = grad.norm();
  double scale = 1.0;
  if (options_.max_grad_norm > 0.0 && norm > options_.max_grad_norm) {
    scale = options_.max_grad_norm / (norm + 1e-12);
  }
  ++t_;
  m_ = options_.beta1 * m_ + (1.0 - options_.beta1) * scale * grad;
  v_ = options_.beta2 * v_ + (1.0 - options_.beta2) * (scale * grad).cwiseAbs2();
  const double bias1 = 1.0 - std::pow(options_.beta1, static_cast<double>(t_));
  const double bias2 = 1.0 - std::pow(options_.beta2, static_cast<double>(t_));
  const double step = options_.learning_rate * std::sqrt(bias2) / bias1;
  params.array() -= step * m_.array() / (v_.array().sqrt() + options_.epsilon);
  return norm;
}

}  // namespace tif
