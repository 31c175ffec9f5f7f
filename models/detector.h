// The one interface of the three unsupervised detectors (LOF, Isolation Forest, autoencoder).
//
// Convention, as scikit-learn's score_samples: higher scores are more normal. A detector's
// `offset` is the score at its contamination percentile on its training data (scikit-learn's
// offset_); the trust decision uses a threshold that is this offset or one calibrated on
// held-out baseline data (TrustModel, models/trust_model.h): trusted iff score >= threshold.
#ifndef TIF_MODELS_DETECTOR_H_
#define TIF_MODELS_DETECTOR_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/byte_io.h"

namespace tif {

// kDynamics is the learned-dynamics default (dynamics_model.h): it is not a feature detector and
// has no Detector implementation; FilterModel runs it instead of features + TrustModel.
enum class DetectorKind : uint32_t {
  kLof = 0,
  kIsolationForest = 1,
  kAutoencoder = 2,
  kDynamics = 3,
};

// Each kind's name, as the API, the flags and the defaults table (models/detector_defaults.h)
// spell it.
inline constexpr std::pair<DetectorKind, std::string_view> kDetectorKindNames[] = {
    {DetectorKind::kLof, "lof"},
    {DetectorKind::kIsolationForest, "iforest"},
    {DetectorKind::kAutoencoder, "autoencoder"},
    {DetectorKind::kDynamics, "dynamics"},
};

std::string DetectorKindName(DetectorKind kind);  // "lof", "iforest", "autoencoder", "dynamics"
// INVALID_ARGUMENT listing the valid names.
absl::StatusOr<DetectorKind> DetectorKindByName(const std::string& name);

// The kind a name of the defaults table names, at compile time, so that a misspelt default does
// not compile. Names that come from outside go through DetectorKindByName.
consteval DetectorKind DetectorKindNamed(std::string_view name) {
  for (const auto& [kind, kind_name] : kDetectorKindNames) {
    if (kind_name == name) return kind;
  }
  throw "not a detector kind";  // not a constant expression: a compile error
}

// Fitted detectors are immutable and shared as std::shared_ptr<const Detector>; every method is
// safe to call concurrently.
class Detector {
 public:
  virtual ~Detector() = default;
  virtual DetectorKind kind() const = 0;
  virtual int dimension() const = 0;
  // REQUIRES: x.size() == dimension(), finite.
  virtual double ScoreSample(const Eigen::VectorXd& x) const = 0;
  // Training-data score at the contamination percentile (scikit-learn's offset_).
  virtual double offset() const = 0;
  virtual size_t MemoryBytes() const = 0;
  virtual void Serialize(ByteWriter& writer) const = 0;

  // Scores of every row of x (n x dimension()).
  Eigen::VectorXd ScoreSamples(const Eigen::MatrixXd& x) const;
};

// INVALID_ARGUMENT unless 0 < contamination <= 0.5 (scikit-learn's range).
absl::Status ValidateContamination(double contamination);

// Reads a detector written by Serialize (the kind tag comes first).
absl::StatusOr<std::unique_ptr<Detector>> DeserializeDetector(ByteReader& reader);

}  // namespace tif

#endif  // TIF_MODELS_DETECTOR_H_
