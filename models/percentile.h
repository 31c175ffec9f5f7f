// numpy.percentile with the default "linear" method: on sorted v of length n,
// h = (n - 1) q / 100, value = v[floor h] + frac(h) (v[floor h + 1] - v[floor h]).
#ifndef TIF_MODELS_PERCENTILE_H_
#define TIF_MODELS_PERCENTILE_H_

#include <algorithm>
#include <cmath>
#include <vector>

#include "Eigen/Core"

namespace tif {

// REQUIRES: values non-empty, 0 <= q <= 100.
inline double Percentile(const Eigen::VectorXd& values, double q) {
  std::vector<double> v(values.data(), values.data() + values.size());
  std::sort(v.begin(), v.end());
  const double h = (v.size() - 1) * q / 100.0;
  const size_t lo = static_cast<size_t>(std::floor(h));
  if (lo + 1 >= v.size()) return v.back();
  return v[lo] + (h - lo) * (v[lo + 1] - v[lo]);
}

}  // namespace tif

#endif  // TIF_MODELS_PERCENTILE_H_
