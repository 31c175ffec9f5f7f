#include "models/lof.h"

#include <algorithm>

#include "Eigen/Eigenvalues"
#include "absl/strings/str_cat.h"
#include "common/parallel.h"
#include "models/percentile.h"
#include "models/stored_format.h"

namespace tif {
namespace {

constexpr double kLrdEpsilon = 1e-10;  // scikit-learn's term in lrd's denominator

absl::Status ValidateFitInput(const Eigen::MatrixXd& x, const LofOptions& o) {
  if (o.n_neighbors < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("n_neighbors is ", o.n_neighbors, ", expected >= 1"));
  }
  if (auto s = ValidateContamination(o.contamination); !s.ok()) return s;
  if (x.rows() < o.n_neighbors + 1) {
    return absl::InvalidArgumentError(absl::StrCat("baseline has ", x.rows(),
                                                   " vectors, LOF with n_neighbors ",
                                                   o.n_neighbors, " needs at least ",
                                                   o.n_neighbors + 1));
  }
  if (x.cols() < 1) return absl::InvalidArgumentError("baseline vectors have no features");
  if (!x.allFinite()) return absl::InvalidArgumentError("baseline holds NaN or Inf values");
  return absl::OkStatus();
}

// The floor under k-distances: the options' own, else the `distance_floor_quantile` quantile of
// the positive training k-distances, else (none positive) `fallback`.
double DistanceFloor(const Eigen::VectorXd& k_distance, const LofOptions& options,
                     double fallback) {
  if (options.distance_floor > 0) return options.distance_floor;
  std::vector<double> positive;
  for (int i = 0; i < k_distance.size(); ++i) {
    if (k_distance(i) > 0) positive.push_back(k_distance(i));
  }
  if (positive.empty()) return fallback;
  return Percentile(Eigen::Map<const Eigen::VectorXd>(positive.data(), positive.size()),
                    100.0 * options.distance_floor_quantile);
}

}  // namespace

absl::StatusOr<std::unique_ptr<Lof>> Lof::Fit(const Eigen::MatrixXd& x, const LofOptions& options) {
  if (auto s = ValidateFitInput(x, options); !s.ok()) return s;
  const int d = static_cast<int>(x.cols());
  Eigen::MatrixXd rotation = Eigen::MatrixXd::Identity(d, d);
  if (!options.sklearn_exact) {
    const Eigen::MatrixXd centred = x.rowwise() - x.colwise().mean();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(centred.transpose() * centred);
    if (eigen.info() == Eigen::Success) rotation = eigen.eigenvectors().transpose();
  }
  const Eigen::MatrixXd points = rotation * x.transpose();
  auto tree = KdTree::Build(points);
  if (!tree.ok()) return tree.status();
  const int n = static_cast<int>(x.rows());
  const int k = std::max(1, std::min(options.n_neighbors, n - 1));
  std::unique_ptr<Lof> lof(new Lof(*std::move(tree), k));
  lof->rotation_ = std::move(rotation);
  lof->contamination_ = options.contamination;
  if (auto s = lof->ComputeTrainingStatistics(points, options); !s.ok()) return s;
  return lof;
}

absl::Status Lof::ComputeTrainingStatistics(const Eigen::MatrixXd& points,
                                            const LofOptions& options) {
  const int n = static_cast<int>(points.cols());
  const int k = k_;
  // Neighbours of every training point among the others (k of them, row-major n x k).
  std::vector<int> neighbors(static_cast<size_t>(n) * k);
  std::vector<double> distances(static_cast<size_t>(n) * k);
  // A thread per 256 points at most: below that, starting one costs more than it saves.
  ParallelRanges(n, std::max(1, std::min(options.threads, n / 256 + 1)), [&](int begin, int end) {
    std::vector<Neighbor> found;
    for (int i = begin; i < end; ++i) {
      tree_.Query(points.col(i).data(), k + 1, &found);
      // Drop the point itself; if it is not among the k + 1 (more than k duplicates), drop the
      // first neighbour instead, as scikit-learn does.
      int drop = 0;
      for (int j = 0; j < static_cast<int>(found.size()); ++j) {
        if (found[j].index == i) {
          drop = j;
          break;
        }
      }
      int out = 0;
      for (int j = 0; j < static_cast<int>(found.size()) && out < k; ++j) {
        if (j == drop) continue;
        neighbors[static_cast<size_t>(i) * k + out] = found[j].index;
        distances[static_cast<size_t>(i) * k + out] = found[j].distance;
        ++out;
      }
    }
  });
  k_distance_.resize(n);
  for (int i = 0; i < n; ++i) k_distance_(i) = distances[static_cast<size_t>(i) * k + k - 1];
  if (!options.sklearn_exact) {
    distance_floor_ = DistanceFloor(k_distance_, options, distance_floor_);
    k_distance_ = k_distance_.cwiseMax(distance_floor_);
  }
  lrd_.resize(n);
  for (int i = 0; i < n; ++i) {
    double reach = 0;
    for (int j = 0; j < k; ++j) {
      const size_t at = static_cast<size_t>(i) * k + j;
      reach += std::max(distances[at], k_distance_(neighbors[at]));
    }
    lrd_(i) = 1.0 / (reach / k + kLrdEpsilon);
  }
  training_scores_.resize(n);
  for (int i = 0; i < n; ++i) {
    double sum = 0;
    for (int j = 0; j < k; ++j) sum += lrd_(neighbors[static_cast<size_t>(i) * k + j]);
    training_scores_(i) = -(sum / k) / lrd_(i);
  }
  offset_ = Percentile(training_scores_, 100.0 * options.contamination);
  return absl::OkStatus();
}

double Lof::ScoreSample(const Eigen::VectorXd& x) const {
  thread_local std::vector<Neighbor> found;
  thread_local Eigen::VectorXd rotated;
  rotated.noalias() = rotation_ * x;
  tree_.Query(rotated.data(), k_, &found);
  double reach = 0;
  double lrd_sum = 0;
  for (const Neighbor& nb : found) {
    reach += std::max(nb.distance, k_distance_(nb.index));
    lrd_sum += lrd_(nb.index);
  }
  const double k = static_cast<double>(found.size());
  const double lrd_x = 1.0 / (reach / k + kLrdEpsilon);
  return -(lrd_sum / k) / lrd_x;
}

size_t Lof::MemoryBytes() const {
  return sizeof(*this) + tree_.MemoryBytes() + sizeof(double) * rotation_.size() +
         sizeof(double) * (k_distance_.size() + lrd_.size() + training_scores_.size());
}

template <typename Fields, typename Self>
void Lof::StoredFields(Fields& f, Self& self) {
  f.Field("LOF k", self.k);
  f.Field("LOF distance floor", self.distance_floor);
  f.Field("LOF contamination", self.contamination);
  f.Field("LOF offset", self.offset);
  f.Field("LOF rotation", self.rotation);
  f.Field("LOF points", self.points);
  f.Field("LOF k-distances", self.k_distance);
  f.Field("LOF local reachability densities", self.lrd);
  f.Field("LOF training scores", self.training_scores);
}

void Lof::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  f.Field("detector kind", kind(), DetectorKind::kAutoencoder);
  const Stored stored{k_,
                      distance_floor_,
                      contamination_,
                      offset_,
                      rotation_,
                      tree_.OriginalPoints(),
                      k_distance_,
                      lrd_,
                      training_scores_};
  StoredFields(f, stored);
}

absl::StatusOr<std::unique_ptr<Lof>> Lof::Deserialize(ByteReader& r) {
  Stored s;
  FieldReader f(r);
  StoredFields(f, s);
  if (!f.ok()) return f.status();
  if (s.rotation.rows() != s.points.rows() || s.rotation.cols() != s.points.rows() ||
      !s.rotation.allFinite()) {
    return r.Error(absl::StrCat("LOF rotation is ", s.rotation.rows(), " x ", s.rotation.cols(),
                                " for ", s.points.rows(), "-dimensional points"));
  }
  const Eigen::Index n = s.points.cols();
  if (n < 2 || s.k < 1 || s.k >= n || s.k_distance.size() != n || s.lrd.size() != n ||
      s.training_scores.size() != n || !s.points.allFinite() || !s.k_distance.allFinite() ||
      !s.lrd.allFinite() || !std::isfinite(s.offset)) {
    return r.Error(absl::StrCat("LOF state is inconsistent (", n, " points, k ", s.k, ")"));
  }
  auto tree = KdTree::Build(s.points);
  if (!tree.ok()) return r.Error(tree.status().message());
  std::unique_ptr<Lof> lof(new Lof(*std::move(tree), s.k));
  lof->rotation_ = std::move(s.rotation);
  lof->distance_floor_ = s.distance_floor;
  lof->contamination_ = s.contamination;
  lof->offset_ = s.offset;
  lof->k_distance_ = std::move(s.k_distance);
  lof->lrd_ = std::move(s.lrd);
  lof->training_scores_ = std::move(s.training_scores);
  return lof;
}

}  // namespace tif
