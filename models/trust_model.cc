#include "models/trust_model.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "models/autoencoder.h"
#include "models/isolation_forest.h"
#include "models/knn_index.h"
#include "models/lof.h"
#include "models/percentile.h"
#include "models/stored_format.h"

namespace tif {
namespace {

constexpr char kMagic[] = "TIFDET";

double RobustSpread(const Eigen::VectorXd& scores) {
  const double median = Percentile(scores, 50);
  const double mad = Percentile((scores.array() - median).abs().matrix(), 50) * 1.4826;
  if (mad > 0 && std::isfinite(mad)) return mad;
  const double sd = std::sqrt((scores.array() - scores.mean()).square().mean());
  return sd > 0 && std::isfinite(sd) ? sd : 1.0;
}

// The lof_floor_quantile of the distances from (up to 4,000 evenly spaced) calibration points to
// their k-th nearest fit point.
absl::StatusOr<double> NoveltyDistance(const Eigen::MatrixXd& fit, const Eigen::MatrixXd& calibration,
                                       const DetectorSpec& spec) {
  const Eigen::MatrixXd points = fit.transpose();
  auto tree = KdTree::Build(points);
  if (!tree.ok()) return tree.status();
  const int k = std::max(1, std::min<int>(spec.n_neighbors, static_cast<int>(fit.rows()) - 1));
  const Eigen::Index n = calibration.rows();
  const Eigen::Index samples = std::min<Eigen::Index>(n, 4000);
  Eigen::VectorXd distances(samples);
  std::vector<Neighbor> found;
  Eigen::VectorXd q(calibration.cols());
  for (Eigen::Index i = 0; i < samples; ++i) {
    q = calibration.row(i * n / samples).transpose();
    tree->Query(q.data(), k, &found);
    distances(i) = found.back().distance;
  }
  return Percentile(distances, 100.0 * spec.lof_floor_quantile);
}

}  // namespace

absl::Status ValidateDetectorSpec(const DetectorSpec& s) {
  if (auto st = ValidateContamination(s.contamination); !st.ok()) return st;
  if (s.kind == DetectorKind::kLof && (s.n_neighbors < 1 || s.n_neighbors > 1000)) {
    return absl::InvalidArgumentError(
        absl::StrCat("n_neighbors is ", s.n_neighbors, ", expected 1..1000"));
  }
  if (s.kind == DetectorKind::kIsolationForest &&
      (s.n_estimators < 1 || s.n_estimators > 10000 || s.max_samples < 2)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "isolation forest needs n_estimators in 1..10000 and max_samples >= 2, got ",
        s.n_estimators, " and ", s.max_samples));
  }
  if (s.kind == DetectorKind::kAutoencoder && (s.autoencoder_epochs < 1 || s.autoencoder_epochs > 10000)) {
    return absl::InvalidArgumentError(
        absl::StrCat("autoencoder_epochs is ", s.autoencoder_epochs, ", expected 1..10000"));
  }
  return absl::OkStatus();
}

namespace {

absl::Status ValidateBaseline(const Eigen::MatrixXd& fit, const Eigen::MatrixXd& calibration) {
  if (fit.rows() == 0 || fit.cols() == 0) {
    return absl::InvalidArgumentError("baseline is empty: no feature vectors to fit on");
  }
  if (calibration.rows() > 0 && calibration.cols() != fit.cols()) {
    return absl::InvalidArgumentError(absl::StrCat("calibration vectors have ", calibration.cols(),
                                                   " features, fit vectors ", fit.cols()));
  }
  if (!fit.allFinite() || !calibration.allFinite()) {
    return absl::InvalidArgumentError("baseline holds NaN or Inf values");
  }
  return absl::OkStatus();
}

// The spec's detector fitted on the standardized fit vectors `z` (LOF's novelty floor from the
// calibration vectors, standardized by `scaler`).
absl::StatusOr<std::unique_ptr<Detector>> FitDetector(const Eigen::MatrixXd& z,
                                                      const Eigen::MatrixXd& calibration,
                                                      const StandardScaler& scaler,
                                                      const DetectorSpec& spec) {
  std::unique_ptr<Detector> detector;
  switch (spec.kind) {
    case DetectorKind::kLof: {
      LofOptions options{.n_neighbors = spec.n_neighbors,
                         .contamination = spec.contamination,
                         .sklearn_exact = spec.sklearn_exact,
                         .distance_floor_quantile = spec.lof_floor_quantile,
                         .threads = spec.threads};
      if (!spec.sklearn_exact && calibration.rows() > 0) {
        auto floor = NoveltyDistance(z, scaler.TransformRows(calibration), spec);
        if (!floor.ok()) return floor.status();
        options.distance_floor = *floor;
      }
      auto d = Lof::Fit(z, options);
      if (!d.ok()) return d.status();
      detector = *std::move(d);
      break;
    }
    case DetectorKind::kIsolationForest: {
      auto d = IsolationForest::Fit(z, {.n_estimators = spec.n_estimators,
                                        .max_samples = spec.max_samples,
                                        .contamination = spec.contamination,
                                        .seed = spec.seed});
      if (!d.ok()) return d.status();
      detector = *std::move(d);
      break;
    }
    case DetectorKind::kDynamics:
      return absl::InvalidArgumentError(
          "the dynamics detector is not fitted on feature vectors (FilterModel fits it)");
    case DetectorKind::kAutoencoder: {
      AutoencoderOptions o;
      o.epochs = spec.autoencoder_epochs;
      o.contamination = spec.contamination;
      o.seed = spec.seed;
      auto d = Autoencoder::Fit(z, o);
      if (!d.ok()) return d.status();
      detector = *std::move(d);
      break;
    }
  }
  return detector;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const TrustModel>> TrustModel::Fit(
    const Eigen::MatrixXd& fit, const Eigen::MatrixXd& calibration, const DetectorSpec& spec) {
  if (auto s = ValidateDetectorSpec(spec); !s.ok()) return s;
  if (auto s = ValidateBaseline(fit, calibration); !s.ok()) return s;
  StandardScaler scaler = StandardScaler::Identity(static_cast<int>(fit.cols()));
  if (spec.standardize) {
    auto fitted = StandardScaler::Fit(fit);
    if (!fitted.ok()) return fitted.status();
    scaler = *std::move(fitted);
  }
  const Eigen::MatrixXd z = scaler.TransformRows(fit);
  auto detector = FitDetector(z, calibration, scaler, spec);
  if (!detector.ok()) return detector.status();
  std::shared_ptr<TrustModel> model(
      new TrustModel(spec, std::move(scaler), *std::move(detector)));
  model->fit_rows_ = fit.rows();
  model->calibration_rows_ = calibration.rows();
  Eigen::VectorXd reference;
  if (calibration.rows() > 0) {
    reference = model->detector_->ScoreSamples(model->scaler_.TransformRows(calibration));
    model->threshold_ = Percentile(reference, 100.0 * spec.contamination);
  } else {
    reference = model->detector_->ScoreSamples(z);
    model->threshold_ = model->detector_->offset();
  }
  if (spec.kind == DetectorKind::kLof && !spec.sklearn_exact) {
    model->threshold_ = std::min(model->threshold_, -spec.lof_min_outlier_factor);
  }
  model->spread_ = RobustSpread(reference);
  return std::shared_ptr<const TrustModel>(std::move(model));
}

double TrustModel::Score(const Eigen::VectorXd& features) const {
  return detector_->ScoreSample(scaler_.Transform(features));
}

TrustDecision TrustModel::Decide(const Eigen::VectorXd& features) const {
  TrustDecision d;
  // Values so large that their features overflow (a peer's x = 1e308) have no score: they are
  // as untrusted as a message can be, never NaN.
  d.score = features.allFinite() ? Score(features) : -std::numeric_limits<double>::infinity();
  if (std::isnan(d.score)) d.score = -std::numeric_limits<double>::infinity();
  d.trusted = d.score >= threshold_;
  d.trust = 1.0 / (1.0 + std::exp(-(d.score - threshold_) / spread_));
  if (!(d.trust >= 0 && d.trust <= 1)) d.trust = d.trusted ? 1 : 0;
  return d;
}

size_t TrustModel::MemoryBytes() const {
  return sizeof(*this) + detector_->MemoryBytes() + 2 * sizeof(double) * scaler_.dimension();
}

namespace {

constexpr SealedFormat kDetectorFile{kMagic, "detector file", TrustModel::kFormatVersion, 1};

// What a stored TrustModel records before its scaler and detector.
struct StoredHeader {
  DetectorSpec spec;
  double threshold = 0;
  double spread = 0;
  int64_t fit_rows = 0;
  int64_t calibration_rows = 0;
};

// The stored fields, in order (models/stored_format.h).
template <typename Fields, typename Header, typename Scaler, typename Detector>
void TrustModelFields(Fields& f, Header& h, Scaler& scaler, Detector& detector) {
  f.Field("detector kind", h.spec.kind, DetectorKind::kAutoencoder);
  f.Field("contamination", h.spec.contamination);
  f.Field("LOF neighbours", h.spec.n_neighbors);
  f.Field("LOF scikit-learn exact", h.spec.sklearn_exact);
  f.Field("forest estimators", h.spec.n_estimators);
  f.Field("forest max samples", h.spec.max_samples);
  f.Field("autoencoder epochs", h.spec.autoencoder_epochs);
  f.Field("seed", h.spec.seed);
  f.Field("standardize", h.spec.standardize);
  f.Field("threshold", h.threshold);
  f.Field("spread", h.spread);
  f.Field("fit rows", h.fit_rows);
  f.Field("calibration rows", h.calibration_rows);
  f.Part("scaler", scaler);
  f.Part("detector", detector, DeserializeDetector);
}

absl::Status ValidateHeader(const StoredHeader& h, ByteReader& r) {
  if (auto s = ValidateDetectorSpec(h.spec); !s.ok()) return r.Error(s.message());
  if (!std::isfinite(h.threshold) || !(h.spread > 0) || !std::isfinite(h.spread)) {
    return r.Error("threshold or spread is not finite");
  }
  return absl::OkStatus();
}

}  // namespace

void TrustModel::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  const StoredHeader header{spec_, threshold_, spread_, fit_rows_, calibration_rows_};
  TrustModelFields(f, header, scaler_, detector_);
}

absl::StatusOr<std::shared_ptr<const TrustModel>> TrustModel::Deserialize(ByteReader& r) {
  StoredHeader header;
  std::optional<StandardScaler> scaler;
  std::unique_ptr<Detector> detector;
  FieldReader f(r);
  TrustModelFields(f, header, scaler, detector);
  if (!f.ok()) return f.status();
  if (auto s = ValidateHeader(header, r); !s.ok()) return s;
  const DetectorSpec& spec = header.spec;
  if (detector->kind() != spec.kind || detector->dimension() != scaler->dimension()) {
    return r.Error(absl::StrCat("detector (", DetectorKindName(detector->kind()), ", ",
                                detector->dimension(), " features) does not match the spec (",
                                DetectorKindName(spec.kind), ", ", scaler->dimension(), ")"));
  }
  std::shared_ptr<TrustModel> model(new TrustModel(spec, *std::move(scaler), std::move(detector)));
  model->threshold_ = header.threshold;
  model->spread_ = header.spread;
  model->fit_rows_ = header.fit_rows;
  model->calibration_rows_ = header.calibration_rows;
  return std::shared_ptr<const TrustModel>(std::move(model));
}

std::string TrustModel::ToBytes() const {
  return Seal(kDetectorFile, [this](FieldWriter& f) { f.Part("trust model", *this); });
}

absl::StatusOr<std::shared_ptr<const TrustModel>> TrustModel::FromBytes(absl::string_view bytes) {
  std::shared_ptr<const TrustModel> model;
  auto s = Unseal(kDetectorFile, bytes, [&model](FieldReader& f) { f.Part("trust model", model); });
  if (!s.ok()) return s;
  return model;
}

}  // namespace tif
