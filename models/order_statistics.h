// Small statistics shared by the default detector's parts.
#ifndef TIF_MODELS_ORDER_STATISTICS_H_
#define TIF_MODELS_ORDER_STATISTICS_H_

#include <vector>

#include "Eigen/Cholesky"
#include "Eigen/Core"

namespace tif {

// d2 itself, or the largest double for a non-finite or negative one: huge finite inputs
// overflow, and an overflowed distance is as far as a distance can be.
double Saturated(double d2);
// r' cov^-1 r, saturated.
double Mahalanobis(const Eigen::LDLT<Eigen::MatrixXd>& cov, const Eigen::VectorXd& r);
// Samples of one size kept one after the other in `flat` (a big baseline has millions, and one
// allocation each cost more than their statistics), read back as the columns of a matrix.
inline void AppendSample(const Eigen::VectorXd& x, std::vector<double>& flat) {
  flat.insert(flat.end(), x.data(), x.data() + x.size());
}
inline Eigen::Map<const Eigen::MatrixXd> SampleColumns(const std::vector<double>& flat,
                                                       Eigen::Index rows) {
  return {flat.data(), rows, static_cast<Eigen::Index>(flat.size()) / rows};
}
// Mean and covariance of the samples (columns) `keep` selects (null: all), the covariance
// floored (1e-6 + 1e-9 of its trace on the diagonal) so that a sender that never moved
// relative to the receiver still has an invertible spread.
struct SampleMoments {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};
SampleMoments FlooredMoments(const Eigen::Map<const Eigen::MatrixXd>& xs,
                             const std::vector<bool>* keep = nullptr);
// The ceil((n + 1)(1 - alpha))-th smallest value; +inf when that rank exceeds n.
double ConformalQuantile(std::vector<double> values, double alpha);
// The upper median (0 for none).
double Median(std::vector<double> values);

}  // namespace tif

#endif  // TIF_MODELS_ORDER_STATISTICS_H_
