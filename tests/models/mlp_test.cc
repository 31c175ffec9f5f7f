#include "models/mlp.h"

#include <random>
#include <vector>

#include "gtest/gtest.h"
#include "tests/testing/status_matchers.h"

namespace tif {
namespace {

using ::tif::testing::StatusIs;

// Loss = sum of w .* Forward(x): its gradient with respect to the output is w.
double Loss(const Mlp& mlp, const Eigen::MatrixXd& x, const Eigen::MatrixXd& w) {
  return (mlp.Forward(x).array() * w.array()).sum();
}

void CheckGradients(Activation activation) {
  auto mlp = Mlp::Create({5, {7, 6}, 3, activation, 1.3, 0.7}, 42);
  ASSERT_TRUE(mlp.ok());
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd x(5, 4), w(3, 4);
  for (int i = 0; i < x.size(); ++i) x.data()[i] = normal(rng);
  for (int i = 0; i < w.size(); ++i) w.data()[i] = normal(rng);
  // Random biases, so ReLU kinks are not all at zero.
  Eigen::VectorXd params = mlp->GetParameters();
  for (int i = 0; i < params.size(); ++i) params(i) += 0.1 * normal(rng);
  mlp->SetParameters(params);

  MlpCache cache;
  mlp->Forward(x, &cache);
  Eigen::MatrixXd grad_input;
  const Eigen::VectorXd grad = mlp->Backward(cache, w, &grad_input);
  const double h = 1e-6;
  for (int i = 0; i < params.size(); ++i) {
    Eigen::VectorXd p = params;
    p(i) += h;
    mlp->SetParameters(p);
    const double up = Loss(*mlp, x, w);
    p(i) -= 2 * h;
    mlp->SetParameters(p);
    const double down = Loss(*mlp, x, w);
    EXPECT_NEAR(grad(i), (up - down) / (2 * h), 1e-6 * (1 + std::abs(grad(i)))) << "param " << i;
  }
  mlp->SetParameters(params);
  for (int i = 0; i < x.size(); ++i) {
    Eigen::MatrixXd xp = x;
    xp.data()[i] += h;
    const double up = Loss(*mlp, xp, w);
    xp.data()[i] -= 2 * h;
    const double down = Loss(*mlp, xp, w);
    EXPECT_NEAR(grad_input.data()[i], (up - down) / (2 * h), 1e-6) << "input " << i;
  }
}

TEST(MlpTest, TanhGradientsMatchFiniteDifferences) { CheckGradients(Activation::kTanh); }
TEST(MlpTest, ReluGradientsMatchFiniteDifferences) { CheckGradients(Activation::kRelu); }
TEST(MlpTest, IdentityGradientsMatchFiniteDifferences) { CheckGradients(Activation::kIdentity); }

TEST(MlpTest, PredictEqualsBatchForward) {
  auto mlp = Mlp::Create({4, {8}, 2}, 3);
  ASSERT_TRUE(mlp.ok());
  Eigen::MatrixXd x = Eigen::MatrixXd::Random(4, 3);
  const Eigen::MatrixXd batch = mlp->Forward(x);
  for (int c = 0; c < 3; ++c) {
    EXPECT_TRUE(mlp->Predict(x.col(c)).isApprox(batch.col(c), 1e-14));
  }
}

TEST(MlpTest, OrthogonalInitialisationHasOrthonormalRowsTimesGain) {
  auto mlp = Mlp::Create({16, {8}, 4, Activation::kTanh, 2.0, 1.0}, 11);
  ASSERT_TRUE(mlp.ok());
  // First layer is 8 x 16: its rows are orthonormal times the gain.
  const Eigen::VectorXd p = mlp->GetParameters();
  const Eigen::Map<const Eigen::MatrixXd> w(p.data(), 8, 16);
  EXPECT_TRUE((w * w.transpose()).isApprox(4.0 * Eigen::MatrixXd::Identity(8, 8), 1e-12));
}

TEST(MlpTest, SameSeedSameWeights) {
  auto a = Mlp::Create({3, {5}, 2}, 9);
  auto b = Mlp::Create({3, {5}, 2}, 9);
  auto c = Mlp::Create({3, {5}, 2}, 10);
  EXPECT_EQ(a->GetParameters(), b->GetParameters());
  EXPECT_NE(a->GetParameters(), c->GetParameters());
}

TEST(MlpTest, RejectsBadSizes) {
  EXPECT_THAT(Mlp::Create({0, {5}, 2}, 1), StatusIs(absl::StatusCode::kInvalidArgument));
  EXPECT_THAT(Mlp::Create({3, {0}, 2}, 1), StatusIs(absl::StatusCode::kInvalidArgument));
}

TEST(MlpTest, SerializationRoundTripIsExact) {
  auto mlp = Mlp::Create({6, {9, 4}, 3, Activation::kRelu}, 5);
  ByteWriter w;
  mlp->Serialize(w);
  ByteReader r(w.data(), "test MLP");
  auto back = Mlp::Deserialize(r);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->GetParameters(), mlp->GetParameters());
  const Eigen::VectorXd x = Eigen::VectorXd::LinSpaced(6, -1, 1);
  EXPECT_EQ(back->Predict(x), mlp->Predict(x));
  // Every strict prefix is rejected as truncated.
  for (size_t cut = 0; cut < w.data().size(); cut += 7) {
    ByteReader tr(absl::string_view(w.data()).substr(0, cut), "test MLP");
    EXPECT_THAT(Mlp::Deserialize(tr), StatusIs(absl::StatusCode::kDataLoss)) << cut;
  }
}

TEST(AdamTest, MinimisesAQuadratic) {
  Adam adam(2, {.learning_rate = 0.1, .epsilon = 1e-8});
  Eigen::VectorXd x(2);
  x << 3.0, -2.0;
  for (int i = 0; i < 500; ++i) {
    const Eigen::VectorXd grad = 2 * (x - Eigen::Vector2d(1.0, 0.5));
    adam.Step(grad, x);
  }
  EXPECT_NEAR(x(0), 1.0, 1e-3);
  EXPECT_NEAR(x(1), 0.5, 1e-3);
}

TEST(AdamTest, ClipsTheGlobalGradientNorm) {
  // Clipping rescales the whole gradient to norm 1 (global, not per component) before the
  // moments see it: the clipped optimiser on raw gradients equals a plain one on gradients
  // rescaled by hand. A first Adam step moves by lr whatever the scale, so it takes steps of
  // different norms to tell them apart.
  const std::vector<Eigen::Vector2d> grads = {{30, 40}, {0.3, -0.1}, {-6, 8}, {0.05, 0.2}};
  Adam clipped(2, {.learning_rate = 0.1, .max_grad_norm = 1.0});
  Adam plain(2, {.learning_rate = 0.1, .max_grad_norm = 0.0});
  Adam unclipped(2, {.learning_rate = 0.1, .max_grad_norm = 0.0});
  Eigen::VectorXd x = Eigen::VectorXd::Zero(2), y = x, z = x;
  for (const Eigen::Vector2d& g : grads) {
    EXPECT_DOUBLE_EQ(clipped.Step(g, x), g.norm());  // the norm before clipping
    plain.Step(g.norm() > 1 ? Eigen::Vector2d(g / g.norm()) : g, y);
    unclipped.Step(g, z);
  }
  EXPECT_NEAR((x - y).norm(), 0, 1e-9);
  EXPECT_GT((x - z).norm(), 0.01);  // clipping changed the path
}

}  // namespace
}  // namespace tif
