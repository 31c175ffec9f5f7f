// A small fully connected network with forward, backward and parameter access, shared by the MAPPO
// actors and critics (sim/) and the autoencoder detector. Batches are column-major: each column of
// the input matrix is one sample, so a batch is one GEMM per layer.
#ifndef TIF_MODELS_MLP_H_
#define TIF_MODELS_MLP_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/byte_io.h"

namespace tif {

enum class Activation : uint32_t { kTanh = 0, kRelu = 1, kIdentity = 2 };

struct MlpOptions {
  int input_size = 0;
  std::vector<int> hidden_sizes = {64, 64};
  int output_size = 0;
  Activation hidden_activation = Activation::kTanh;
  // Orthogonal initialisation gains (as in the public PPO/MAPPO implementations): sqrt(2) for
  // hidden layers, a small gain (0.01) on a policy's last layer so the initial policy is near zero.
  double hidden_gain = 1.4142135623730951;
  double output_gain = 1.0;
};

// Activations of one forward pass, kept for Backward.
struct MlpCache {
  std::vector<Eigen::MatrixXd> layer_inputs;  // input of each layer
  std::vector<Eigen::MatrixXd> layer_outputs;  // post-activation output of each layer
};

// Thread-safety: const methods are safe to call concurrently; SetParameters is not.
class Mlp {
 public:
  // INVALID_ARGUMENT for non-positive sizes. The same seed gives the same weights.
  static absl::StatusOr<Mlp> Create(const MlpOptions& options, uint64_t seed);
  static absl::StatusOr<Mlp> Deserialize(ByteReader& reader);
  void Serialize(ByteWriter& writer) const;

  int input_size() const { return static_cast<int>(weights_.front().cols()); }
  int output_size() const { return static_cast<int>(weights_.back().rows()); }
  int num_layers() const { return static_cast<int>(weights_.size()); }

  // REQUIRES: x.rows() == input_size().
  Eigen::MatrixXd Forward(const Eigen::MatrixXd& x) const;
  Eigen::MatrixXd Forward(const Eigen::MatrixXd& x, MlpCache* cache) const;
  // Single sample, the inference path.
  Eigen::VectorXd Predict(const Eigen::VectorXd& x) const;

  // Gradient of a loss with respect to the flat parameters, given dLoss/dOutput of the cached pass.
  // If `grad_input` is non-null it receives dLoss/dInput.
  Eigen::VectorXd Backward(const MlpCache& cache, const Eigen::MatrixXd& grad_output,
                           Eigen::MatrixXd* grad_input = nullptr) const;

  // Flat parameter vector: for each layer, W (column-major) then b.
  int num_parameters() const;
  Eigen::VectorXd GetParameters() const;
  // REQUIRES: params.size() == num_parameters().
  void SetParameters(const Eigen::VectorXd& params);

 private:
  Mlp(std::vector<Eigen::MatrixXd> weights, std::vector<Eigen::VectorXd> biases,
      Activation hidden_activation)
      : weights_(std::move(weights)),
        biases_(std::move(biases)),
        hidden_activation_(hidden_activation) {}

  void ApplyActivation(int layer, Eigen::MatrixXd& z) const;
  // The stored fields, in order (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  // Why the layers read are not a network, or OK.
  absl::Status CheckLayers(ByteReader& reader) const;

  std::vector<Eigen::MatrixXd> weights_;  // out x in
  std::vector<Eigen::VectorXd> biases_;
  Activation hidden_activation_;
};

// Adam (Kingma & Ba) over a flat parameter vector, with optional global-norm gradient clipping.
struct AdamOptions {
  double learning_rate = 5e-4;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-5;
  double max_grad_norm = 0.0;  // 0 disables clipping
};

class Adam {
 public:
  Adam(int num_parameters, const AdamOptions& options);
  // Updates `params` in place. Returns the gradient norm before clipping.
  double Step(const Eigen::VectorXd& grad, Eigen::VectorXd& params);
  void set_learning_rate(double lr) { options_.learning_rate = lr; }

 private:
  AdamOptions options_;
  Eigen::VectorXd m_;
  Eigen::VectorXd v_;
  int64_t t_ = 0;
};

}  // namespace tif

#endif  // TIF_MODELS_MLP_H_
