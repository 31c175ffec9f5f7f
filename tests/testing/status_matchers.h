// A small StatusIs matcher (Abseil 20220623 ships none) for absl::Status and absl::StatusOr<T>.
#ifndef TIF_TESTS_TESTING_STATUS_MATCHERS_H_
#define TIF_TESTS_TESTING_STATUS_MATCHERS_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gmock/gmock.h"

namespace tif::testing {

inline const absl::Status& GetStatus(const absl::Status& s) { return s; }
template <typename T>
const absl::Status& GetStatus(const absl::StatusOr<T>& s) {
  return s.status();
}

MATCHER_P(StatusIs, code,
          std::string("has status code ") + absl::StatusCodeToString(code)) {
  const absl::Status& s = GetStatus(arg);
  *result_listener << "status is " << s.ToString();
  return s.code() == code;
}

MATCHER_P2(StatusIs, code, message_matcher,
           std::string("has status code ") + absl::StatusCodeToString(code)) {
  const absl::Status& s = GetStatus(arg);
  *result_listener << "status is " << s.ToString();
  return s.code() == code &&
         ::testing::ExplainMatchResult(message_matcher, std::string(s.message()), result_listener);
}

#define TIF_ASSERT_OK(expr) ASSERT_TRUE((expr).ok()) << ::tif::testing::GetStatus(expr).ToString()
#define TIF_EXPECT_OK(expr) EXPECT_TRUE((expr).ok()) << ::tif::testing::GetStatus(expr).ToString()

}  // namespace tif::testing

#endif  // TIF_TESTS_TESTING_STATUS_MATCHERS_H_
