// Local Outlier Factor in novelty mode, with the semantics of scikit-learn 1.2's
// LocalOutlierFactor(novelty=True): its fit, score_samples and offset_, as follows (checked
// against scikit-learn's own output by tests/models/lof_test.cc on the fixtures that
// tests/models/make_sklearn_fixtures.py makes; docs/design.md has the tolerance):
//   k = max(1, min(n_neighbors, n - 1));
//   fit: each training point's k nearest other training points (when a point has more exact
//        duplicates than k, one duplicate is dropped instead of the point itself);
//        k_distance(o) = distance to o's k-th neighbour; reach(x, o) = max(d(x, o), k_distance(o));
//        lrd(x) = 1 / (mean_o reach(x, o) + 1e-10);
//        negative_outlier_factor(x) = -mean_o lrd(o) / lrd(x);
//        offset = percentile(negative_outlier_factor, 100 * contamination);
//   score of a new x: its k nearest training points (nothing excluded),
//        score_samples(x) = -mean_o lrd(o) / lrd(x).
//
// The TIF default differs in one documented way (sklearn_exact = false): k-distances are floored
// at the `distance_floor_quantile` quantile of the positive training k-distances. Normal
// operation is full of identical feature vectors (hovering, saturated commands); a k-distance of
// 0 gives those points an lrd of 1e10, and every ordinary new point near such a cluster then gets
// a density ratio in the billions and is flagged, while a wild point far from any cluster may
// not be. The floor caps every density at that of a typical dense neighbourhood, so LOF measures
// how far a point is from the data at the data's own scale. With sklearn_exact = true the
// scores are scikit-learn's.
//
// Speed. In the TIF default the points are rotated onto their principal axes before indexing (an
// orthogonal map: distances are unchanged up to rounding). Feature groups hold exact linear
// dependencies (I's mean, max and min of its own distances, T's norm), so the data spans fewer
// dimensions than it has, and a k-d tree splitting on principal axes prunes far better. The
// exact mode indexes the raw coordinates, so that neighbour ties break as in scikit-learn.
#ifndef TIF_MODELS_LOF_H_
#define TIF_MODELS_LOF_H_

#include <memory>

#include "models/detector.h"
#include "models/knn_index.h"

namespace tif {

struct LofOptions {
  int n_neighbors = 20;
  double contamination = 0.05;
  bool sklearn_exact = false;
  // When !sklearn_exact: the floor is `distance_floor` if positive, else this quantile of the
  // positive training k-distances.
  double distance_floor_quantile = 0.1;
  double distance_floor = 0.0;
  int threads = 2;                       // for the fit's all-points kNN pass
};

class Lof final : public Detector {
 public:
  // `x` is n x d, one sample per row. INVALID_ARGUMENT for fewer than n_neighbors + 1 rows,
  // non-finite values, n_neighbors < 1 or contamination outside (0, 0.5].
  static absl::StatusOr<std::unique_ptr<Lof>> Fit(const Eigen::MatrixXd& x,
                                                  const LofOptions& options);
  // Reads what Serialize wrote after its kind tag (DeserializeDetector reads the tag).
  static absl::StatusOr<std::unique_ptr<Lof>> Deserialize(ByteReader& reader);

  DetectorKind kind() const override { return DetectorKind::kLof; }
  int dimension() const override { return tree_.dimension(); }
  double ScoreSample(const Eigen::VectorXd& x) const override;
  double offset() const override { return offset_; }
  size_t MemoryBytes() const override;
  void Serialize(ByteWriter& writer) const override;

  int k() const { return k_; }
  double distance_floor() const { return distance_floor_; }
  // negative_outlier_factor_ of the training points, in training order.
  const Eigen::VectorXd& training_scores() const { return training_scores_; }

 private:
  Lof(KdTree tree, int k) : tree_(std::move(tree)), k_(k) {}
  // What a stored LOF holds, in order (the tree is rebuilt from its points on reading).
  struct Stored {
    int k = 0;
    double distance_floor = 0;
    double contamination = 0;
    double offset = 0;
    Eigen::MatrixXd rotation;
    Eigen::MatrixXd points;
    Eigen::VectorXd k_distance;
    Eigen::VectorXd lrd;
    Eigen::VectorXd training_scores;
  };
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  absl::Status ComputeTrainingStatistics(const Eigen::MatrixXd& points, const LofOptions& options);

  KdTree tree_;                // over rotation_ * x
  Eigen::MatrixXd rotation_;   // d x d orthogonal; identity in sklearn_exact mode
  int k_;
  double distance_floor_ = 0;
  Eigen::VectorXd k_distance_;  // by training index, floored
  Eigen::VectorXd lrd_;         // by training index
  Eigen::VectorXd training_scores_;
  double offset_ = 0;
  double contamination_ = 0.05;
};

}  // namespace tif

#endif  // TIF_MODELS_LOF_H_
