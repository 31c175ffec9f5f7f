#include "models/isolation_forest.h"

#include <cmath>
#include <numeric>
#include <random>

#include "absl/strings/str_cat.h"
#include "models/percentile.h"

namespace tif {
namespace {

constexpr double kEulerGamma = 0.5772156649;

struct TreeBuilder {
  const Eigen::MatrixXf& x;  // d x n, float32 as scikit-learn compares
  int depth_limit;
  std::mt19937_64& rng;
  std::vector<int> features;  // scratch for drawing features without replacement

  // Appends the subtree over samples [begin, end) of `idx` to `nodes`; returns its id.
  template <typename NodeT>
  int Build(std::vector<int>& idx, int begin, int end, int depth, std::vector<NodeT>& nodes) {
    const int id = static_cast<int>(nodes.size());
    nodes.push_back({-1, depth + AveragePathLength(end - begin), -1, -1});
    if (depth >= depth_limit || end - begin <= 1) return id;
    // Draw features in random order until one is not constant on these samples.
    std::iota(features.begin(), features.end(), 0);
    for (int remaining = static_cast<int>(features.size()); remaining > 0; --remaining) {
      std::uniform_int_distribution<int> pick(0, remaining - 1);
      const int slot = pick(rng);
      const int f = features[slot];
      std::swap(features[slot], features[remaining - 1]);
      float lo = x(f, idx[begin]), hi = lo;
      for (int i = begin + 1; i < end; ++i) {
        lo = std::min(lo, x(f, idx[i]));
        hi = std::max(hi, x(f, idx[i]));
      }
      if (!(hi > lo)) continue;
      std::uniform_real_distribution<double> uniform(lo, hi);
      double threshold = uniform(rng);
      if (threshold >= hi) threshold = lo;  // keep both sides non-empty
      int mid = begin;
      for (int i = begin; i < end; ++i) {
        if (x(f, idx[i]) <= threshold) std::swap(idx[i], idx[mid++]);
      }
      const int left = Build(idx, begin, mid, depth + 1, nodes);
      const int right = Build(idx, mid, end, depth + 1, nodes);
      nodes[id] = {f, threshold, left, right};
      return id;
    }
    return id;  // every feature constant here: a leaf
  }
};

}  // namespace

double AveragePathLength(int64_t n) {
  if (n <= 1) return 0.0;
  if (n == 2) return 1.0;
  const double m = static_cast<double>(n);
  return 2.0 * (std::log(m - 1.0) + kEulerGamma) - 2.0 * (m - 1.0) / m;
}

absl::StatusOr<std::unique_ptr<IsolationForest>> IsolationForest::Fit(
    const Eigen::MatrixXd& x, const IsolationForestOptions& o) {
  if (o.n_estimators < 1 || o.n_estimators > 10000 || o.max_samples < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("isolation forest needs 1..10000 trees and max_samples >= 2, got ",
                     o.n_estimators, " and ", o.max_samples));
  }
  if (auto s = ValidateContamination(o.contamination); !s.ok()) return s;
  if (x.rows() < 2 || x.cols() < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("baseline has ", x.rows(), " vectors, isolation forest needs at least 2"));
  }
  if (!x.allFinite()) return absl::InvalidArgumentError("baseline holds NaN or Inf values");
  const int n = static_cast<int>(x.rows());
  std::unique_ptr<IsolationForest> forest(new IsolationForest());
  forest->dimension_ = static_cast<int>(x.cols());
  forest->max_samples_ = std::min(o.max_samples, n);
  const Eigen::MatrixXf xf = x.transpose().cast<float>();
  std::mt19937_64 rng(o.seed);
  TreeBuilder builder{xf, static_cast<int>(std::ceil(std::log2(std::max(forest->max_samples_, 2)))),
                      rng, std::vector<int>(x.cols())};
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  for (int t = 0; t < o.n_estimators; ++t) {
    // Partial Fisher-Yates: the first max_samples entries become a sample without replacement.
    for (int i = 0; i < forest->max_samples_; ++i) {
      std::uniform_int_distribution<int> pick(i, n - 1);
      std::swap(all[i], all[pick(rng)]);
    }
    std::vector<int> idx(all.begin(), all.begin() + forest->max_samples_);
    forest->tree_roots_.push_back(static_cast<int32_t>(forest->nodes_.size()));
    builder.Build(idx, 0, forest->max_samples_, 0, forest->nodes_);
  }
  forest->offset_ = 0;
  const Eigen::VectorXd training = forest->ScoreSamples(x);
  forest->offset_ = Percentile(training, 100.0 * o.contamination);
  return forest;
}

double IsolationForest::ScoreSample(const Eigen::VectorXd& x) const {
  double total = 0;
  for (int32_t root : tree_roots_) {
    int32_t node = root;
    while (nodes_[node].feature >= 0) {
      const Node& nd = nodes_[node];
      const double v = static_cast<float>(x(nd.feature));
      node = v <= nd.threshold ? nd.left : nd.right;
    }
    total += nodes_[node].threshold;
  }
  const double mean_path = total / tree_roots_.size();
  return -std::pow(2.0, -mean_path / AveragePathLength(max_samples_));
}

size_t IsolationForest::MemoryBytes() const {
  return sizeof(*this) + nodes_.size() * sizeof(Node) + tree_roots_.size() * sizeof(int32_t);
}

void IsolationForest::Serialize(ByteWriter& w) const {
  w.U32(static_cast<uint32_t>(kind()));
  w.U32(static_cast<uint32_t>(dimension_));
  w.U32(static_cast<uint32_t>(max_samples_));
  w.F64(offset_);
  w.U64(tree_roots_.size());
  for (int32_t r : tree_roots_) w.U32(static_cast<uint32_t>(r));
  w.U64(nodes_.size());
  for (const Node& nd : nodes_) {
    w.U32(static_cast<uint32_t>(nd.feature + 1));
    w.F64(nd.threshold);
    w.U32(static_cast<uint32_t>(nd.left + 1));
    w.U32(static_cast<uint32_t>(nd.right + 1));
  }
}

absl::StatusOr<std::unique_ptr<IsolationForest>> IsolationForest::Deserialize(ByteReader& r) {
  std::unique_ptr<IsolationForest> f(new IsolationForest());
  auto dim = r.U32();
  if (!dim.ok()) return dim.status();
  auto max_samples = r.U32();
  if (!max_samples.ok()) return max_samples.status();
  auto offset = r.F64();
  if (!offset.ok()) return offset.status();
  auto trees = r.U64();
  if (!trees.ok()) return trees.status();
  if (*dim < 1 || *dim > 100000 || *max_samples < 2 || *trees < 1 || *trees > 10000 ||
      !std::isfinite(*offset)) {
    return r.Error("isolation forest header is out of range");
  }
  f->dimension_ = static_cast<int>(*dim);
  f->max_samples_ = static_cast<int>(*max_samples);
  f->offset_ = *offset;
  for (uint64_t t = 0; t < *trees; ++t) {
    auto root = r.U32();
    if (!root.ok()) return root.status();
    f->tree_roots_.push_back(static_cast<int32_t>(*root));
  }
  auto count = r.U64();
  if (!count.ok()) return count.status();
  if (*count > r.remaining() / 20) return r.Error("isolation forest node count is implausible");
  for (uint64_t i = 0; i < *count; ++i) {
    auto feature = r.U32();
    if (!feature.ok()) return feature.status();
    auto threshold = r.F64();
    if (!threshold.ok()) return threshold.status();
    auto left = r.U32();
    if (!left.ok()) return left.status();
    auto right = r.U32();
    if (!right.ok()) return right.status();
    f->nodes_.push_back({static_cast<int32_t>(*feature) - 1, *threshold,
                         static_cast<int32_t>(*left) - 1, static_cast<int32_t>(*right) - 1});
  }
  // Structural check: every reference in range and pointing forward, so scoring terminates.
  const int32_t n = static_cast<int32_t>(f->nodes_.size());
  for (int32_t root : f->tree_roots_) {
    if (root < 0 || root >= n) return r.Error("isolation forest root out of range");
  }
  for (int32_t i = 0; i < n; ++i) {
    const Node& nd = f->nodes_[i];
    if (nd.feature < -1 || nd.feature >= f->dimension_ || !std::isfinite(nd.threshold)) {
      return r.Error(absl::StrCat("isolation forest node ", i, " is invalid"));
    }
    if (nd.feature >= 0 && (nd.left <= i || nd.right <= i || nd.left >= n || nd.right >= n)) {
      return r.Error(absl::StrCat("isolation forest node ", i, " has invalid children"));
    }
  }
  return f;
}

}  // namespace tif
