#include "models/lof.h"

#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/knn_index.h"
#include "tests/testing/fixtures.h"
#include "tests/testing/status_matchers.h"

namespace tif {
namespace {

using ::tif::testing::Fixture;
using ::tif::testing::StatusIs;


void ExpectRelativelyNear(const Eigen::VectorXd& actual, const Eigen::VectorXd& expected,
                          double tolerance) {
  ASSERT_EQ(actual.size(), expected.size());
  for (Eigen::Index i = 0; i < actual.size(); ++i) {
    EXPECT_NEAR(actual(i), expected(i), tolerance * std::abs(expected(i))) << "row " << i;
  }
}

struct ParityCase {
  std::string name;
  int n_neighbors;
  double contamination;
};

class LofParityTest : public ::testing::TestWithParam<ParityCase> {};

TEST_P(LofParityTest, MatchesScikitLearnNovelty) {
  const ParityCase& c = GetParam();
  const Eigen::MatrixXd train = Fixture(c.name + "_train.csv");
  const Eigen::MatrixXd queries = Fixture(c.name + "_queries.csv");
  auto lof = Lof::Fit(train, {.n_neighbors = c.n_neighbors,
                              .contamination = c.contamination,
                              .sklearn_exact = true});
  ASSERT_TRUE(lof.ok()) << lof.status();
  ExpectRelativelyNear((*lof)->training_scores(), Fixture(c.name + "_train_scores.csv").col(0),
                       1e-9);
  EXPECT_NEAR((*lof)->offset(), Fixture(c.name + "_offset.csv")(0, 0),
              1e-9 * std::abs((*lof)->offset()));
  const Eigen::VectorXd scores = (*lof)->ScoreSamples(queries);
  ExpectRelativelyNear(scores, Fixture(c.name + "_query_scores.csv").col(0), 1e-9);
  const Eigen::VectorXd predict = Fixture(c.name + "_predict.csv").col(0);
  for (Eigen::Index i = 0; i < scores.size(); ++i) {
    const double mine = scores(i) - (*lof)->offset() < 0 ? -1.0 : 1.0;
    EXPECT_EQ(mine, predict(i)) << "query " << i;
  }
}

INSTANTIATE_TEST_SUITE_P(Fixtures, LofParityTest,
                         ::testing::Values(ParityCase{"lof_clusters", 20, 0.05},
                                           ParityCase{"lof_duplicates", 10, 0.1},
                                           ParityCase{"lof_wide", 20, 0.05}),
                         [](const auto& info) { return info.param.name; });

TEST(KdTreeTest, EqualsBruteForceOnRandomDataWithTies) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  for (int d : {1, 2, 5, 14, 30}) {
    Eigen::MatrixXd points(d, 2000);
    for (int i = 0; i < points.size(); ++i) points.data()[i] = normal(rng);
    // Duplicated points and a coarse grid create exact distance ties.
    for (int i = 0; i < 200; ++i) points.col(1000 + i) = points.col(i % 7);
    for (int i = 1500; i < 1700; ++i) points.col(i) = points.col(i).array().round();
    auto tree = KdTree::Build(points, 8);
    ASSERT_TRUE(tree.ok());
    std::vector<Neighbor> a, b;
    for (int q = 0; q < 200; ++q) {
      Eigen::VectorXd query(d);
      if (q % 3 == 0) {
        query = points.col(q * 7);
      } else {
        for (int i = 0; i < d; ++i) query(i) = normal(rng);
        if (q % 3 == 1) query = query.array().round();
      }
      for (int k : {1, 5, 21, 60}) {
        tree->Query(query.data(), k, &a);
        BruteForceQuery(points, query.data(), k, &b);
        ASSERT_EQ(a, b) << "d=" << d << " q=" << q << " k=" << k;
      }
    }
  }
}

TEST(LofTest, RejectsBadInput) {
  const Eigen::MatrixXd small = Eigen::MatrixXd::Random(20, 3);
  EXPECT_THAT(Lof::Fit(small, {.n_neighbors = 20}),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("at least 21")));
  Eigen::MatrixXd nan = Eigen::MatrixXd::Random(50, 3);
  nan(4, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(Lof::Fit(nan, {}), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(Lof::Fit(Eigen::MatrixXd::Random(50, 3), {.contamination = 0.7}),
              StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(Lof::Fit(Eigen::MatrixXd::Random(50, 3), {.n_neighbors = 0}),
              StatusIs(absl::StatusCode::kInvalidArgument));
}

// The trap of normal operation: a baseline dominated by identical vectors. In scikit-learn's
// semantics the duplicates' lrd is 1e10, and ordinary points near them look like gross outliers;
// the TIF default (distance floor) keeps ordinary points trusted and still flags gross ones.
TEST(LofTest, BaselineFullOfDuplicatesStillFlagsGrossOutliersOnly) {
  std::mt19937_64 rng(8);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd train(3000, 4);
  for (int i = 0; i < 3000; ++i) {
    if (i % 3 != 0) {
      train.row(i) << 1.0, 0.0, 0.0, 0.0;  // two thirds: steady flight, identical vectors
    } else {
      for (int j = 0; j < 4; ++j) train(i, j) = normal(rng) * 0.3;
    }
  }
  auto exact = Lof::Fit(train, {.sklearn_exact = true});
  auto tif = Lof::Fit(train, {});
  ASSERT_TRUE(exact.ok() && tif.ok());
  EXPECT_GT((*tif)->distance_floor(), 0.0);

  // Ordinary messages: steady flight with tiny jitter.
  int exact_flags = 0, tif_flags = 0;
  for (int q = 0; q < 200; ++q) {
    Eigen::VectorXd x(4);
    x << 1.0 + 1e-4 * normal(rng), 1e-4 * normal(rng), 1e-4 * normal(rng), 1e-4 * normal(rng);
    exact_flags += (*exact)->ScoreSample(x) < (*exact)->offset();
    tif_flags += (*tif)->ScoreSample(x) < (*tif)->offset();
  }
  EXPECT_GT(exact_flags, 150) << "expected the degenerate exact mode to flag near-duplicates";
  EXPECT_LT(tif_flags, 20);
  // Gross outliers are still flagged by the TIF default.
  for (double scale : {5.0, 20.0, 1000.0}) {
    Eigen::VectorXd wild = Eigen::VectorXd::Constant(4, scale);
    EXPECT_LT((*tif)->ScoreSample(wild), (*tif)->offset()) << scale;
  }
}

TEST(LofTest, SerializationRoundTripIsBitIdentical) {
  const Eigen::MatrixXd train = Fixture("lof_clusters_train.csv");
  const Eigen::MatrixXd queries = Fixture("lof_clusters_queries.csv");
  auto lof = Lof::Fit(train, {});
  ASSERT_TRUE(lof.ok());
  ByteWriter w;
  (*lof)->Serialize(w);
  ByteReader r(w.data(), "LOF");
  auto back = DeserializeDetector(r);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ((*back)->offset(), (*lof)->offset());
  EXPECT_EQ((*back)->ScoreSamples(queries), (*lof)->ScoreSamples(queries));
  EXPECT_LT((*lof)->MemoryBytes(), 200000u);
}

}  // namespace
}  // namespace tif
