// A fitted trust model on feature vectors: optional standardisation, one detector, and the
// decision threshold, self-configured by the contamination parameter.
//
// Threshold. With a calibration set (feature vectors of baseline data held out from the fit) the
// threshold is the contamination percentile of the calibration scores, so that about that share
// of *new* normal messages is flagged. Training points score optimistically (each is its own
// nearest neighbour for LOF; a forest has seen them), which is why the held-out set is the
// default in the filter (agent_filter.h). Without one, the threshold is the detector's own
// offset on its training data, exactly as scikit-learn's offset_.
//
// LOF's distance floor (lof.h) in the TIF default is set from the data, not a constant: with a
// calibration set it is the lof_floor_quantile (median) of the calibration points' distances to
// their k-th nearest fit point, i.e. how far a normal message of an unseen episode typically is
// from the baseline. Normal operation is a set of tight per-episode clusters (steady flight at one
// heading, hovering); without this floor a new episode's steady state sits between clusters whose
// densities are enormous, and is flagged throughout. Without a calibration set the floor is that
// quantile of the training k-distances. Also, LOF never flags a point whose outlier factor is below
// lof_min_outlier_factor (1: denser than its neighbours), which floored densities make common.
//
// Trust score in [0, 1]: sigmoid((score - threshold) / spread), spread the median absolute
// deviation (x 1.4826) of the threshold-setting scores. It is 0.5 at the threshold; a message is
// trusted iff score >= threshold, i.e. iff trust >= 0.5.
#ifndef TIF_MODELS_TRUST_MODEL_H_
#define TIF_MODELS_TRUST_MODEL_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "models/detector.h"
#include "models/detector_defaults.h"
#include "models/standard_scaler.h"

namespace tif {

struct DetectorSpec {
  DetectorKind kind = DetectorKindNamed(defaults::kLibraryDetectorKind);
  double contamination = defaults::kContamination;  // the paper's detectors: share flagged
  // dynamics: the share of clean messages flagged in clean flight (dynamics_model.h)
  double false_alarm_budget = defaults::kFalseAlarmBudget;
  // Dynamics: the bound of the condition scale (DynamicsOptions::max_condition_scale).
  double max_condition_scale = defaults::kMaxConditionScale;
  // Dynamics: the share of the budget the placement evidence may spend
  // (DynamicsOptions::placement_share); 0 disables it.
  double placement_share = defaults::kPlacementShare;
  int n_neighbors = defaults::kLofNeighbors;  // LOF
  bool sklearn_exact = false;   // LOF: no distance floor (scikit-learn parity)
  // LOF distance floor (not sklearn_exact), see the file comment.
  double lof_floor_quantile = 0.5;
  double lof_min_outlier_factor = 1.0;  // LOF (not sklearn_exact): never flag LOF below this
  int n_estimators = 100;       // Isolation Forest
  int max_samples = 256;        // Isolation Forest
  int autoencoder_epochs = 30;  // autoencoder
  uint64_t seed = 0;            // Isolation Forest and autoencoder
  bool standardize = true;      // fit a StandardScaler on the fit rows first
  int threads = 2;              // LOF fit
};

absl::Status ValidateDetectorSpec(const DetectorSpec& spec);

struct TrustDecision {
  double score = 0;   // the detector's score (higher = more normal)
  double trust = 1;   // in [0, 1], 0.5 at the threshold
  bool trusted = true;
};

// Immutable; shared as std::shared_ptr<const TrustModel>; Decide is safe to call concurrently.
class TrustModel {
 public:
  static constexpr uint32_t kFormatVersion = 1;

  // `fit` and `calibration` are n x d (rows are samples); calibration may have 0 rows.
  // INVALID_ARGUMENT for bad specs, mismatched widths, non-finite values or too few rows.
  static absl::StatusOr<std::shared_ptr<const TrustModel>> Fit(const Eigen::MatrixXd& fit,
                                                               const Eigen::MatrixXd& calibration,
                                                               const DetectorSpec& spec);

  // REQUIRES: features.size() == dimension(), finite.
  TrustDecision Decide(const Eigen::VectorXd& features) const;
  double Score(const Eigen::VectorXd& features) const;

  int dimension() const { return scaler_.dimension(); }
  const DetectorSpec& spec() const { return spec_; }
  const Detector& detector() const { return *detector_; }
  const StandardScaler& scaler() const { return scaler_; }
  double threshold() const { return threshold_; }
  double spread() const { return spread_; }
  int64_t fit_rows() const { return fit_rows_; }
  int64_t calibration_rows() const { return calibration_rows_; }
  size_t MemoryBytes() const;

  // Sealed ("TIFDET", version, checksum) for tif-detect files.
  std::string ToBytes() const;
  static absl::StatusOr<std::shared_ptr<const TrustModel>> FromBytes(absl::string_view bytes);
  // Unsealed, for embedding in a larger sealed record.
  void Serialize(ByteWriter& writer) const;
  static absl::StatusOr<std::shared_ptr<const TrustModel>> Deserialize(ByteReader& reader);

 private:
  TrustModel(DetectorSpec spec, StandardScaler scaler, std::unique_ptr<Detector> detector)
      : spec_(spec), scaler_(std::move(scaler)), detector_(std::move(detector)) {}

  DetectorSpec spec_;
  StandardScaler scaler_;
  std::unique_ptr<Detector> detector_;
  double threshold_ = 0;
  double spread_ = 1;
  int64_t fit_rows_ = 0;
  int64_t calibration_rows_ = 0;
};

}  // namespace tif

#endif  // TIF_MODELS_TRUST_MODEL_H_
