#include "models/knn_index.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace tif {
namespace {

double SquaredDistance(const double* a, const double* b, int d) {
  double s = 0;
  for (int i = 0; i < d; ++i) {
    const double t = a[i] - b[i];
    s += t * t;
  }
  return s;
}

// Keeps the k smallest (squared distance, index) pairs as a max-heap.
class BoundedHeap {
 public:
  explicit BoundedHeap(int k) : k_(k) { heap_.reserve(k); }
  bool full() const { return static_cast<int>(heap_.size()) == k_; }
  double worst() const { return heap_.front().distance; }
  void Offer(double d2, int index) {
    const Neighbor n{d2, index};
    if (!full()) {
      heap_.push_back(n);
      std::push_heap(heap_.begin(), heap_.end());
    } else if (n < heap_.front()) {
      std::pop_heap(heap_.begin(), heap_.end());
      heap_.back() = n;
      std::push_heap(heap_.begin(), heap_.end());
    }
  }
  void Finish(std::vector<Neighbor>* out) {
    std::sort_heap(heap_.begin(), heap_.end());
    for (auto& n : heap_) n.distance = std::sqrt(n.distance);
    *out = std::move(heap_);
  }

 private:
  int k_;
  std::vector<Neighbor> heap_;
};

}  // namespace

absl::StatusOr<KdTree> KdTree::Build(const Eigen::MatrixXd& points, int leaf_size) {
  if (points.cols() == 0 || points.rows() == 0) {
    return absl::InvalidArgumentError("cannot index an empty point set");
  }
  if (!points.allFinite()) return absl::InvalidArgumentError("points must be finite");
  KdTree tree;
  std::vector<int> order(points.cols());
  std::iota(order.begin(), order.end(), 0);
  const int max_nodes = 2 * static_cast<int>(points.cols() / std::max(1, leaf_size) + 1);
  tree.nodes_.reserve(max_nodes);
  tree.box_lo_.resize(points.rows(), max_nodes);
  tree.box_hi_.resize(points.rows(), max_nodes);
  tree.BuildNode(0, static_cast<int>(points.cols()), std::max(1, leaf_size), order, points);
  tree.box_lo_.conservativeResize(Eigen::NoChange, static_cast<Eigen::Index>(tree.nodes_.size()));
  tree.box_hi_.conservativeResize(Eigen::NoChange, static_cast<Eigen::Index>(tree.nodes_.size()));
  tree.points_.resize(points.rows(), points.cols());
  for (size_t i = 0; i < order.size(); ++i) tree.points_.col(i) = points.col(order[i]);
  tree.index_ = std::move(order);
  return tree;
}

int KdTree::BuildNode(int begin, int end, int leaf_size, std::vector<int>& order,
                      const Eigen::MatrixXd& source) {
  const int id = static_cast<int>(nodes_.size());
  nodes_.push_back({begin, end, -1, -1, -1, 0.0});
  if (id >= box_lo_.cols()) {
    box_lo_.conservativeResize(Eigen::NoChange, 2 * box_lo_.cols() + 1);
    box_hi_.conservativeResize(Eigen::NoChange, 2 * box_hi_.cols() + 1);
  }
  Eigen::VectorXd lo = source.col(order[begin]);
  Eigen::VectorXd hi = lo;
  for (int i = begin + 1; i < end; ++i) {
    lo = lo.cwiseMin(source.col(order[i]));
    hi = hi.cwiseMax(source.col(order[i]));
  }
  box_lo_.col(id) = lo;
  box_hi_.col(id) = hi;
  if (end - begin <= leaf_size) return id;
  int split_dim = 0;
  (hi - lo).maxCoeff(&split_dim);
  if (hi(split_dim) == lo(split_dim)) return id;  // all points identical: keep as one leaf
  const int mid = begin + (end - begin) / 2;
  std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                   [&](int a, int b) { return source(split_dim, a) < source(split_dim, b); });
  const double split_value = source(split_dim, order[mid]);
  const int left = BuildNode(begin, mid, leaf_size, order, source);
  const int right = BuildNode(mid, end, leaf_size, order, source);
  nodes_[id].left = left;
  nodes_[id].right = right;
  nodes_[id].split_dim = split_dim;
  nodes_[id].split_value = split_value;
  return id;
}

// Depth-first, near side first, with the incremental lower bound of Arya and Mount: `offsets[i]`
// is the query's distance to the current cell along dimension i, and `lower_bound` the squared
// distance to the cell. A cell is skipped only when strictly farther than the current k-th
// neighbour, so ties are never lost. Leaves are also checked against their points' bounding box,
// which is tighter than the cell.
template <typename Heap>
void KdTree::Search(int id, const double* query, double* offsets, double lower_bound,
                    Heap& heap) const {
  const Node& node = nodes_[id];
  const int d = dimension();
  if (node.left < 0) {
    if (heap.full()) {
      const double* lo = box_lo_.col(id).data();
      const double* hi = box_hi_.col(id).data();
      double box = 0;
      for (int i = 0; i < d; ++i) {
        const double q = query[i];
        const double t = q < lo[i] ? lo[i] - q : (q > hi[i] ? q - hi[i] : 0.0);
        box += t * t;
      }
      if (box > heap.worst()) return;
    }
    for (int i = node.begin; i < node.end; ++i) {
      heap.Offer(SquaredDistance(query, points_.col(i).data(), d), index_[i]);
    }
    return;
  }
  const int s = node.split_dim;
  const double diff = query[s] - node.split_value;
  const int near = diff <= 0 ? node.left : node.right;
  const int far = diff <= 0 ? node.right : node.left;
  Search(near, query, offsets, lower_bound, heap);
  const double old = offsets[s];
  const double far_bound = lower_bound - old * old + diff * diff;
  if (!heap.full() || far_bound <= heap.worst()) {
    offsets[s] = diff;
    Search(far, query, offsets, far_bound, heap);
    offsets[s] = old;
  }
}

void KdTree::Query(const double* query, int k, std::vector<Neighbor>* out) const {
  k = std::min(k, size());
  BoundedHeap heap(k);
  thread_local std::vector<double> offsets;
  offsets.assign(dimension(), 0.0);
  Search(0, query, offsets.data(), 0.0, heap);
  heap.Finish(out);
}

Eigen::MatrixXd KdTree::OriginalPoints() const {
  Eigen::MatrixXd original(points_.rows(), points_.cols());
  for (size_t i = 0; i < index_.size(); ++i) original.col(index_[i]) = points_.col(i);
  return original;
}

size_t KdTree::MemoryBytes() const {
  return sizeof(double) * (points_.size() + box_lo_.size() + box_hi_.size()) +
         sizeof(int) * index_.size() + sizeof(Node) * nodes_.size();
}

void BruteForceQuery(const Eigen::MatrixXd& points, const double* query, int k,
                     std::vector<Neighbor>* out) {
  k = std::min<int>(k, static_cast<int>(points.cols()));
  BoundedHeap heap(k);
  const int d = static_cast<int>(points.rows());
  for (int i = 0; i < points.cols(); ++i) {
    heap.Offer(SquaredDistance(query, points.col(i).data(), d), i);
  }
  heap.Finish(out);
}

}  // namespace tif
