// Exact k-nearest-neighbour search under the Euclidean distance.
//
// KdTree: a balanced k-d tree (median split on the widest dimension, bounding box per node,
// nearest child first, pruning only when a box is strictly farther than the current k-th
// neighbour), so results are exact. Ties are broken by training index: the neighbours of a query
// are the k smallest (distance, index) pairs, the order scikit-learn's brute-force path yields
// and what makes LOF reproducible on data with duplicated points.
#ifndef TIF_MODELS_KNN_INDEX_H_
#define TIF_MODELS_KNN_INDEX_H_

#include <cstddef>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"

namespace tif {

struct Neighbor {
  double distance;
  int index;
  bool operator<(const Neighbor& o) const {
    return distance < o.distance || (distance == o.distance && index < o.index);
  }
  bool operator==(const Neighbor& o) const = default;
};

// Immutable after Build; Query is safe to call concurrently.
class KdTree {
 public:
  // `points` is d x n (one point per column). INVALID_ARGUMENT when empty or non-finite.
  static absl::StatusOr<KdTree> Build(const Eigen::MatrixXd& points, int leaf_size = 32);

  // The min(k, size()) nearest points to `query` (d values), sorted by (distance, index).
  void Query(const double* query, int k, std::vector<Neighbor>* out) const;

  int size() const { return static_cast<int>(points_.cols()); }
  int dimension() const { return static_cast<int>(points_.rows()); }
  // The indexed points in their original order (d x n), for serialisation.
  Eigen::MatrixXd OriginalPoints() const;
  // Heap bytes held (points, permutation, nodes and their boxes).
  size_t MemoryBytes() const;

 private:
  struct Node {
    int begin, end;      // range in tree order
    int left, right;     // child node ids, -1 for a leaf
    int split_dim;       // internal nodes: left holds coordinate <= split_value, right >=
    double split_value;
  };
  template <typename Heap>
  void Search(int node, const double* query, double* offsets, double lower_bound,
              Heap& heap) const;
  KdTree() = default;
  int BuildNode(int begin, int end, int leaf_size, std::vector<int>& order,
                const Eigen::MatrixXd& source);

  Eigen::MatrixXd points_;       // d x n in tree order
  std::vector<int> index_;       // tree position -> original index
  std::vector<Node> nodes_;
  Eigen::MatrixXd box_lo_;       // d x nodes
  Eigen::MatrixXd box_hi_;
};

// The reference the tree is tested and benchmarked against: a full scan with the same ordering.
void BruteForceQuery(const Eigen::MatrixXd& points, const double* query, int k,
                     std::vector<Neighbor>* out);

}  // namespace tif

#endif  // TIF_MODELS_KNN_INDEX_H_
