// Autoencoder detector on the shared MLP (mlp.h): trained with Adam to reconstruct standardised
// baseline feature vectors; the anomaly measure is the mean squared reconstruction error, the
// score its negative (higher = more normal), and the offset the score at the contamination
// percentile, i.e. the (1 - contamination) percentile of training errors (the paper's 5.4.2).
#ifndef TIF_MODELS_AUTOENCODER_H_
#define TIF_MODELS_AUTOENCODER_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "models/detector.h"
#include "models/mlp.h"

namespace tif {

struct AutoencoderOptions {
  // Empty: {max(8, 2d), max(2, d / 2), max(8, 2d)} for d input features.
  std::vector<int> hidden_sizes;
  int epochs = 30;
  int batch_size = 256;
  double learning_rate = 1e-3;
  double contamination = 0.05;
  uint64_t seed = 0;
};

class Autoencoder final : public Detector {
 public:
  // `x` is n x d. INVALID_ARGUMENT for fewer than 2 rows, non-finite values or bad options.
  static absl::StatusOr<std::unique_ptr<Autoencoder>> Fit(const Eigen::MatrixXd& x,
                                                          const AutoencoderOptions& options);
  // Reads what Serialize wrote after its kind tag.
  static absl::StatusOr<std::unique_ptr<Autoencoder>> Deserialize(ByteReader& reader);

  DetectorKind kind() const override { return DetectorKind::kAutoencoder; }
  int dimension() const override { return network_.input_size(); }
  double ScoreSample(const Eigen::VectorXd& x) const override;
  double offset() const override { return offset_; }
  size_t MemoryBytes() const override;
  void Serialize(ByteWriter& writer) const override;

  double ReconstructionError(const Eigen::VectorXd& x) const;
  double final_training_loss() const { return final_loss_; }

 private:
  explicit Autoencoder(Mlp network) : network_(std::move(network)) {}
  // What a stored autoencoder holds, in order (models/stored_format.h).
  struct Stored {
    double offset = 0;
    double final_loss = 0;
    std::optional<Mlp> network;
  };
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);

  Mlp network_;
  double offset_ = 0;
  double final_loss_ = 0;
};

}  // namespace tif

#endif  // TIF_MODELS_AUTOENCODER_H_
