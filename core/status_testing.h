// GoogleTest checks of Status and StatusOr<T> that print the error when they fail (a bare
// EXPECT_TRUE(s.ok()) prints only "false"). For tests only: includes gtest.
//
//   EXO_EXPECT_OK(store->Commit(...));           // Status or StatusOr<T>
//   EXO_ASSERT_OK(loaded) << "more context";
//   EXO_ASSERT_OK_AND_ASSIGN(Sequence sequence, OpenSequence(dir));
#ifndef EXO_CORE_STATUS_TESTING_H_
#define EXO_CORE_STATUS_TESTING_H_

#include <gtest/gtest.h>

#include "core/status.h"

namespace exo::testing {

inline const Status& StatusOf(const Status& status) { return status; }
template <typename T>
const Status& StatusOf(const StatusOr<T>& status_or) {
  return status_or.status();
}

// For EXPECT_PRED_FORMAT1: "<expression> is <code>: <message>" when not OK.
template <typename S>
::testing::AssertionResult IsOk(const char* expression, const S& status) {
  const Status& s = StatusOf(status);
  if (s.ok()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << expression << " is " << s.ToString();
}

}  // namespace exo::testing

#define EXO_EXPECT_OK(expression) EXPECT_PRED_FORMAT1(::exo::testing::IsOk, expression)
#define EXO_ASSERT_OK(expression) ASSERT_PRED_FORMAT1(::exo::testing::IsOk, expression)

#define EXO_STATUS_TESTING_CONCAT_INNER(a, b) a##b
#define EXO_STATUS_TESTING_CONCAT(a, b) EXO_STATUS_TESTING_CONCAT_INNER(a, b)
// Asserts that `expression` (a StatusOr<T>) is OK and moves its value into `declaration`.
#define EXO_ASSERT_OK_AND_ASSIGN(declaration, expression)                                        \
  auto EXO_STATUS_TESTING_CONCAT(exo_status_or_, __LINE__) = (expression);                       \
  ASSERT_PRED_FORMAT1(::exo::testing::IsOk, EXO_STATUS_TESTING_CONCAT(exo_status_or_, __LINE__)) \
      << #expression;                                                                            \
  declaration = *std::move(EXO_STATUS_TESTING_CONCAT(exo_status_or_, __LINE__))

#endif  // EXO_CORE_STATUS_TESTING_H_
