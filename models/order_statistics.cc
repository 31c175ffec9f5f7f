#include "models/order_statistics.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tif {

double Saturated(double d2) {
  return std::isfinite(d2) && d2 >= 0 ? d2 : std::numeric_limits<double>::max();
}

double Mahalanobis(const Eigen::LDLT<Eigen::MatrixXd>& cov, const Eigen::VectorXd& r) {
  // Scratch per thread: the detectors take several distances per message, and a solve that
  // allocates its result each time cost more than the solve.
  thread_local Eigen::VectorXd solved;
  solved = cov.solve(r);
  return Saturated(r.dot(solved));
}

SampleMoments FlooredMoments(const Eigen::Map<const Eigen::MatrixXd>& xs,
                             const std::vector<bool>* keep) {
  const Eigen::Index p = xs.rows();
  SampleMoments m{Eigen::VectorXd::Zero(p), Eigen::MatrixXd::Zero(p, p)};
  const auto kept = [&](Eigen::Index i) { return keep == nullptr || (*keep)[i]; };
  double count = 0;
  for (Eigen::Index i = 0; i < xs.cols(); ++i) {
    if (kept(i)) m.mean += xs.col(i), ++count;
  }
  m.mean /= std::max(count, 1.0);
  Eigen::VectorXd u;
  for (Eigen::Index i = 0; i < xs.cols(); ++i) {
    if (!kept(i)) continue;
    u = xs.col(i) - m.mean;
    m.covariance.noalias() += u * u.transpose();
  }
  m.covariance /= std::max(count, 1.0);
  m.covariance.diagonal().array() += 1e-6 + 1e-9 * m.covariance.trace();
  return m;
}

double ConformalQuantile(std::vector<double> values, double alpha) {
  const size_t n = values.size();
  const double rank = std::ceil((static_cast<double>(n) + 1) * (1 - alpha));
  if (n == 0 || rank > static_cast<double>(n)) return std::numeric_limits<double>::infinity();
  const size_t k = static_cast<size_t>(std::max(1.0, rank)) - 1;
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

}  // namespace tif
