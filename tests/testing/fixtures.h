// Reads a committed scikit-learn fixture (tests/models/fixtures/NAME) as a matrix.
#ifndef TIF_TESTS_TESTING_FIXTURES_H_
#define TIF_TESTS_TESTING_FIXTURES_H_

#include <string>

#include "common/csv.h"
#include "gtest/gtest.h"

namespace tif::testing {

inline Eigen::MatrixXd Fixture(const std::string& name) {
  auto m = ReadCsvMatrix(std::string(TIF_SOURCE_DIR) + "/tests/models/fixtures/" + name);
  EXPECT_TRUE(m.ok()) << m.status();
  return m.ok() ? *m : Eigen::MatrixXd();
}

}  // namespace tif::testing

#endif  // TIF_TESTS_TESTING_FIXTURES_H_
