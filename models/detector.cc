#include "models/detector.h"

#include "absl/strings/str_cat.h"
#include "models/autoencoder.h"
#include "models/isolation_forest.h"
#include "models/lof.h"
#include "models/stored_format.h"

namespace tif {

std::string DetectorKindName(DetectorKind kind) {
  for (const auto& [k, name] : kDetectorKindNames) {
    if (k == kind) return std::string(name);
  }
  return "unknown";
}

absl::StatusOr<DetectorKind> DetectorKindByName(const std::string& name) {
  for (const auto& [kind, kind_name] : kDetectorKindNames) {
    if (kind_name == name) return kind;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown detector kind '", name, "', expected dynamics, lof, iforest or autoencoder"));
}

absl::Status ValidateContamination(double contamination) {
  if (!(contamination > 0 && contamination <= 0.5)) {
    return absl::InvalidArgumentError(
        absl::StrCat("contamination is ", contamination, ", expected (0, 0.5]"));
  }
  return absl::OkStatus();
}

Eigen::VectorXd Detector::ScoreSamples(const Eigen::MatrixXd& x) const {
  Eigen::VectorXd scores(x.rows());
  Eigen::VectorXd row(x.cols());
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    row = x.row(i).transpose();
    scores(i) = ScoreSample(row);
  }
  return scores;
}

absl::StatusOr<std::unique_ptr<Detector>> DeserializeDetector(ByteReader& reader) {
  // Each detector's Serialize writes this tag before its own fields.
  FieldReader f(reader);
  DetectorKind kind = DetectorKind::kLof;
  f.Field("detector kind", kind, DetectorKind::kAutoencoder);
  if (!f.ok()) return f.status();
  switch (kind) {
    case DetectorKind::kLof: {
      auto d = Lof::Deserialize(reader);
      if (!d.ok()) return d.status();
      return std::unique_ptr<Detector>(*std::move(d));
    }
    case DetectorKind::kIsolationForest: {
      auto d = IsolationForest::Deserialize(reader);
      if (!d.ok()) return d.status();
      return std::unique_ptr<Detector>(*std::move(d));
    }
    case DetectorKind::kAutoencoder: {
      auto d = Autoencoder::Deserialize(reader);
      if (!d.ok()) return d.status();
      return std::unique_ptr<Detector>(*std::move(d));
    }
    case DetectorKind::kDynamics:
      break;
  }
  return reader.Error(absl::StrCat("detector kind ", DetectorKindName(kind),
                                   " is not stored as a feature detector"));
}

}  // namespace tif
