// Isolation Forest (Liu, Ting & Zhou, 2008) with scikit-learn 1.2's semantics:
//   max_samples = min(256, n) drawn without replacement per tree; depth limit
//   ceil(log2(max(max_samples, 2))); at each node a random feature that is not constant there
//   and a split drawn uniformly between its min and max (inputs compared as float32,
//   x <= t goes left); path length = edges to the leaf + c(n_leaf) with
//   c(n) = 0 for n <= 1, 1 for n == 2, else 2 (ln(n - 1) + 0.5772156649) - 2 (n - 1) / n;
//   score_samples = -2^(-mean path length / c(max_samples));
//   offset = percentile(training score_samples, 100 * contamination).
// Random trees cannot be reproduced draw for draw, so agreement with scikit-learn is statistical;
// the same seed gives the same forest here.
#ifndef TIF_MODELS_ISOLATION_FOREST_H_
#define TIF_MODELS_ISOLATION_FOREST_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "models/detector.h"

namespace tif {

struct IsolationForestOptions {
  int n_estimators = 100;
  int max_samples = 256;
  double contamination = 0.05;
  uint64_t seed = 0;
};

// Average path length of an unsuccessful search in a binary search tree of n points.
double AveragePathLength(int64_t n);

class IsolationForest final : public Detector {
 public:
  // `x` is n x d. INVALID_ARGUMENT for fewer than 2 rows, non-finite values or bad options.
  static absl::StatusOr<std::unique_ptr<IsolationForest>> Fit(const Eigen::MatrixXd& x,
                                                              const IsolationForestOptions& o);
  // Reads what Serialize wrote after its kind tag.
  static absl::StatusOr<std::unique_ptr<IsolationForest>> Deserialize(ByteReader& reader);

  DetectorKind kind() const override { return DetectorKind::kIsolationForest; }
  int dimension() const override { return dimension_; }
  double ScoreSample(const Eigen::VectorXd& x) const override;
  double offset() const override { return offset_; }
  size_t MemoryBytes() const override;
  void Serialize(ByteWriter& writer) const override;

  int max_samples() const { return max_samples_; }
  int num_trees() const { return static_cast<int>(tree_roots_.size()); }

 private:
  struct Node {
    int32_t feature;   // -1 for a leaf
    double threshold;  // leaf: path-length contribution depth + c(n_leaf)
    int32_t left;
    int32_t right;
  };
  IsolationForest() = default;
  // The stored fields, in order (models/stored_format.h).
  template <typename Fields, typename Self>
  static void StoredFields(Fields& f, Self& self);
  // Why the forest read is not one whose scoring terminates, or OK.
  absl::Status CheckStructure(ByteReader& r) const;

  int dimension_ = 0;
  int max_samples_ = 0;
  std::vector<Node> nodes_;         // all trees, each tree's nodes contiguous
  std::vector<int32_t> tree_roots_;
  double offset_ = 0;
};

}  // namespace tif

#endif  // TIF_MODELS_ISOLATION_FOREST_H_
