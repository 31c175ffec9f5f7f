// Isolation Forest and autoencoder behaviour, and the shared detector contract.
#include <algorithm>
#include <numeric>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/autoencoder.h"
#include "models/isolation_forest.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace tif {
namespace {

using ::tif::testing::Fixture;
using ::tif::testing::StatusIs;


Eigen::VectorXd Ranks(const Eigen::VectorXd& v) {
  std::vector<int> order(v.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return v(a) < v(b); });
  Eigen::VectorXd ranks(v.size());
  for (size_t i = 0; i < order.size();) {
    size_t j = i;
    while (j + 1 < order.size() && v(order[j + 1]) == v(order[i])) ++j;
    for (size_t t = i; t <= j; ++t) ranks(order[t]) = (i + j) / 2.0;  // average rank of ties
    i = j + 1;
  }
  return ranks;
}

double Spearman(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  const Eigen::VectorXd ra = Ranks(a), rb = Ranks(b);
  const Eigen::VectorXd ca = ra.array() - ra.mean(), cb = rb.array() - rb.mean();
  return ca.dot(cb) / (ca.norm() * cb.norm());
}

TEST(IsolationForestTest, AveragePathLengthIsExact) {
  EXPECT_EQ(AveragePathLength(0), 0.0);
  EXPECT_EQ(AveragePathLength(1), 0.0);
  EXPECT_EQ(AveragePathLength(2), 1.0);
  EXPECT_NEAR(AveragePathLength(3), 2 * (std::log(2.0) + 0.5772156649) - 4.0 / 3.0, 1e-15);
  EXPECT_NEAR(AveragePathLength(256), 10.244770920116851, 1e-12);
}

TEST(IsolationForestTest, RankingAgreesWithScikitLearn) {
  const Eigen::MatrixXd train = Fixture("lof_clusters_train.csv");
  const Eigen::MatrixXd queries = Fixture("lof_clusters_queries.csv");
  const Eigen::VectorXd sk_queries = Fixture("iforest_query_scores.csv").col(0);
  const Eigen::VectorXd sk_train = Fixture("iforest_train_scores.csv").col(0);
  auto forest = IsolationForest::Fit(train, {.seed = 1});
  ASSERT_TRUE(forest.ok()) << forest.status();
  EXPECT_EQ((*forest)->max_samples(), 256);
  EXPECT_EQ((*forest)->num_trees(), 100);
  const Eigen::VectorXd mine_queries = (*forest)->ScoreSamples(queries);
  const Eigen::VectorXd mine_train = (*forest)->ScoreSamples(train);
  EXPECT_GE(Spearman(mine_queries, sk_queries), 0.95);
  EXPECT_GE(Spearman(mine_train, sk_train), 0.95);
  // Flagged fraction over all points, each with its own offset.
  const double sk_offset = [&] {
    std::vector<double> v(sk_train.data(), sk_train.data() + sk_train.size());
    std::sort(v.begin(), v.end());
    const double h = (v.size() - 1) * 0.05;
    return v[size_t(h)] + (h - size_t(h)) * (v[size_t(h) + 1] - v[size_t(h)]);
  }();
  const double mine = ((mine_queries.array() < (*forest)->offset()).cast<double>().sum() +
                       (mine_train.array() < (*forest)->offset()).cast<double>().sum()) /
                      (queries.rows() + train.rows());
  const double theirs = ((sk_queries.array() < sk_offset).cast<double>().sum() +
                         (sk_train.array() < sk_offset).cast<double>().sum()) /
                        (queries.rows() + train.rows());
  EXPECT_NEAR(mine, theirs, 0.01);
}

TEST(IsolationForestTest, SameSeedSameForestAndRoundTrip) {
  const Eigen::MatrixXd train = Fixture("lof_clusters_train.csv");
  auto a = IsolationForest::Fit(train, {.seed = 4});
  auto b = IsolationForest::Fit(train, {.seed = 4});
  EXPECT_EQ((*a)->ScoreSamples(train), (*b)->ScoreSamples(train));
  ByteWriter w;
  (*a)->Serialize(w);
  ByteReader r(w.data(), "forest");
  auto back = DeserializeDetector(r);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ((*back)->ScoreSamples(train), (*a)->ScoreSamples(train));
}

TEST(IsolationForestTest, RejectsBadInput) {
  EXPECT_THAT(IsolationForest::Fit(Eigen::MatrixXd::Random(1, 3), {}),
              StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(IsolationForest::Fit(Eigen::MatrixXd::Random(10, 3), {.n_estimators = 0}),
              StatusIs(absl::StatusCode::kInvalidArgument));
}

TEST(AutoencoderTest, ThresholdFlagsTheContaminationShareOfTrainingAndGrossOutliers) {
  std::mt19937_64 rng(2);
  std::normal_distribution<double> normal;
  // Data on a 2-D plane inside 6-D: reconstructible through a 3-unit bottleneck.
  Eigen::MatrixXd x(4000, 6);
  for (int i = 0; i < 4000; ++i) {
    const double a = normal(rng), b = normal(rng);
    x.row(i) << a, b, a + b, a - b, 0.5 * a, -b;
    for (int j = 0; j < 6; ++j) x(i, j) += 0.02 * normal(rng);
  }
  auto ae = Autoencoder::Fit(x, {.hidden_sizes = {}, .epochs = 40, .contamination = 0.05, .seed = 3});
  ASSERT_TRUE(ae.ok()) << ae.status();
  const Eigen::VectorXd scores = (*ae)->ScoreSamples(x);
  const double flagged = (scores.array() < (*ae)->offset()).cast<double>().mean();
  EXPECT_NEAR(flagged, 0.05, 0.002);
  // Off-plane points reconstruct badly and are flagged.
  Eigen::VectorXd off(6);
  off << 1, 1, -2, 3, -1, 0.5;
  EXPECT_LT((*ae)->ScoreSample(off), (*ae)->offset());
  // It learned the plane: the loss is a small share of the data's mean variance (about 1.2).
  const double variance = (x.rowwise() - x.colwise().mean()).array().square().mean();
  EXPECT_LT((*ae)->final_training_loss(), 0.1 * variance);
  ByteWriter w;
  (*ae)->Serialize(w);
  ByteReader r(w.data(), "autoencoder");
  auto back = DeserializeDetector(r);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ((*back)->ScoreSample(off), (*ae)->ScoreSample(off));
}

TEST(DetectorTest, KindNames) {
  EXPECT_EQ(*DetectorKindByName("lof"), DetectorKind::kLof);
  EXPECT_EQ(*DetectorKindByName("iforest"), DetectorKind::kIsolationForest);
  EXPECT_EQ(*DetectorKindByName("autoencoder"), DetectorKind::kAutoencoder);
  EXPECT_THAT(DetectorKindByName("svm"),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("lof, iforest")));
}

TEST(DetectorTest, CorruptBytesAreRejected) {
  const Eigen::MatrixXd train = Fixture("lof_clusters_train.csv");
  auto forest = IsolationForest::Fit(train, {.n_estimators = 5, .seed = 1});
  ByteWriter w;
  (*forest)->Serialize(w);
  const std::string bytes = w.data();
  for (size_t cut = 0; cut < bytes.size(); cut += 97) {
    ByteReader r(absl::string_view(bytes).substr(0, cut), "forest");
    EXPECT_FALSE(DeserializeDetector(r).ok()) << cut;
  }
  std::string bad_kind = bytes;
  bad_kind[0] = 9;
  ByteReader r(bad_kind, "forest");
  EXPECT_THAT(DeserializeDetector(r), StatusIs(absl::StatusCode::kDataLoss));
}

}  // namespace
}  // namespace tif
