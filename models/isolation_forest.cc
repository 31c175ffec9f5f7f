#include "models/isolation_forest.h"

#include <cmath>
#include <numeric>
#include <random>

#include "absl/strings/str_cat.h"
#include "models/percentile.h"
#include "models/stored_format.h"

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

template <typename Fields, typename Self>
void IsolationForest::StoredFields(Fields& f, Self& self) {
  f.Field("isolation forest dimension", self.dimension_);
  f.Field("isolation forest max samples", self.max_samples_);
  f.Field("isolation forest offset", self.offset_);
  f.LongSequence("isolation forest trees", self.tree_roots_, 10000,
                 [&f](auto& root) { f.Field("tree root", root); });
  // Features and children are stored plus one, so that "none" (-1, a leaf) is 0.
  f.LongSequence("isolation forest nodes", self.nodes_, std::numeric_limits<uint32_t>::max(),
                 [&f](auto& node) {
                   f.ShiftedInt("node feature", node.feature, 1);
                   f.Field("node threshold", node.threshold);
                   f.ShiftedInt("node left child", node.left, 1);
                   f.ShiftedInt("node right child", node.right, 1);
                 });
}

void IsolationForest::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  f.Field("detector kind", kind(), DetectorKind::kAutoencoder);
  StoredFields(f, *this);
}

absl::Status IsolationForest::CheckStructure(ByteReader& r) const {
  if (dimension_ < 1 || dimension_ > 100000 || max_samples_ < 2 || tree_roots_.empty() ||
      !std::isfinite(offset_)) {
    return r.Error("isolation forest header is out of range");
  }
  // Every reference in range and pointing forward, so scoring terminates.
  const int32_t n = static_cast<int32_t>(nodes_.size());
  for (int32_t root : tree_roots_) {
    if (root < 0 || root >= n) return r.Error("isolation forest root out of range");
  }
  for (int32_t i = 0; i < n; ++i) {
    const Node& nd = nodes_[i];
    if (nd.feature < -1 || nd.feature >= dimension_ || !std::isfinite(nd.threshold)) {
      return r.Error(absl::StrCat("isolation forest node ", i, " is invalid"));
    }
    if (nd.feature >= 0 && (nd.left <= i || nd.right <= i || nd.left >= n || nd.right >= n)) {
      return r.Error(absl::StrCat("isolation forest node ", i, " has invalid children"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<IsolationForest>> IsolationForest::Deserialize(ByteReader& r) {
  std::unique_ptr<IsolationForest> forest(new IsolationForest());
  FieldReader f(r);
  StoredFields(f, *forest);
  if (!f.ok()) return f.status();
  if (auto s = forest->CheckStructure(r); !s.ok()) return s;
  return forest;
}

}  // namespace tif
