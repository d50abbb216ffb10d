#include "core/status.h"

#include <string>

#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo {
namespace {

TEST(StatusTest, DefaultIsOk) {
  const Status status;
  EXO_EXPECT_OK(status);
  EXPECT_EQ(status.code(), StatusCode::kOk);
  EXPECT_EQ(status.ToString(), "OK");
  EXPECT_EQ(status, Status::Ok());
}

TEST(StatusTest, ErrorCarriesCodeAndMessage) {
  const Status status = InvalidArgumentError("rgb.txt:12: expected 'timestamp filename'");
  EXPECT_FALSE(status.ok());
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message(), "rgb.txt:12: expected 'timestamp filename'");
  EXPECT_EQ(status.ToString(), "INVALID_ARGUMENT: rgb.txt:12: expected 'timestamp filename'");
}

TEST(StatusTest, EveryConstructorSetsItsCode) {
  EXPECT_EQ(NotFoundError("x").code(), StatusCode::kNotFound);
  EXPECT_EQ(AlreadyExistsError("x").code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(FailedPreconditionError("x").code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(OutOfRangeError("x").code(), StatusCode::kOutOfRange);
  EXPECT_EQ(DataLossError("x").code(), StatusCode::kDataLoss);
  EXPECT_EQ(ResourceExhaustedError("x").code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(UnauthenticatedError("x").code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(PermissionDeniedError("x").code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(UnavailableError("x").code(), StatusCode::kUnavailable);
  EXPECT_EQ(DeadlineExceededError("x").code(), StatusCode::kDeadlineExceeded);
  EXPECT_EQ(AbortedError("x").code(), StatusCode::kAborted);
  EXPECT_EQ(UnimplementedError("x").code(), StatusCode::kUnimplemented);
  EXPECT_EQ(InternalError("x").code(), StatusCode::kInternal);
  EXPECT_EQ(StatusCodeName(StatusCode::kNotFound), "NOT_FOUND");
  EXPECT_EQ(StatusCodeName(StatusCode::kResourceExhausted), "RESOURCE_EXHAUSTED");
}

TEST(StatusTest, WithContextPrefixesErrorsOnly) {
  const Status error = NotFoundError("no such map");
  const Status wrapped = error.WithContext("GET /maps/7");
  EXPECT_EQ(wrapped.code(), StatusCode::kNotFound);
  EXPECT_EQ(wrapped.message(), "GET /maps/7: no such map");
  EXO_EXPECT_OK(Status::Ok().WithContext("ignored"));
  EXPECT_EQ(Status::Ok().WithContext("ignored").message(), "");
}

TEST(StatusTest, EqualityComparesCodeAndMessage) {
  EXPECT_EQ(NotFoundError("a"), NotFoundError("a"));
  EXPECT_FALSE(NotFoundError("a") == NotFoundError("b"));
  EXPECT_FALSE(NotFoundError("a") == InternalError("a"));
}

StatusOr<int> ParsePositive(int x) {
  if (x <= 0) return OutOfRangeError("not positive: " + std::to_string(x));
  return x;
}

Status CheckTwice(int x) {
  EXO_RETURN_IF_ERROR(ParsePositive(x).status());
  EXO_RETURN_IF_ERROR(ParsePositive(x - 1).status());
  return Status::Ok();
}

StatusOr<int> DoubledPositive(int x) {
  EXO_ASSIGN_OR_RETURN(const int value, ParsePositive(x));
  return 2 * value;
}

TEST(StatusOrTest, HoldsValueOrError) {
  const StatusOr<int> good = ParsePositive(3);
  EXO_ASSERT_OK(good);
  EXPECT_EQ(*good, 3);
  EXPECT_EQ(good.value(), 3);

  const StatusOr<int> bad = ParsePositive(-2);
  EXPECT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(bad.status().message(), "not positive: -2");
}

TEST(StatusOrTest, MovesOutNonCopyableValue) {
  StatusOr<std::string> s(std::string("payload"));
  EXO_ASSERT_OK(s);
  EXPECT_EQ(s->size(), 7u);
  const std::string moved = std::move(s).value();
  EXPECT_EQ(moved, "payload");
}

TEST(StatusOrTest, MacrosPropagateTheFirstError) {
  EXO_EXPECT_OK(CheckTwice(5));
  const Status second = CheckTwice(1);
  EXPECT_EQ(second.code(), StatusCode::kOutOfRange);
  EXPECT_EQ(second.message(), "not positive: 0");

  const StatusOr<int> doubled = DoubledPositive(21);
  EXO_ASSERT_OK(doubled);
  EXPECT_EQ(*doubled, 42);
  EXPECT_EQ(DoubledPositive(0).status().message(), "not positive: 0");
}

// The test helpers (core/status_testing.h) say what the error was.
TEST(StatusTestingTest, AFailedCheckPrintsTheExpressionAndTheStatus) {
  EXPECT_NONFATAL_FAILURE(EXO_EXPECT_OK(NotFoundError("no map 'home'")),
                          "NotFoundError(\"no map 'home'\") is NOT_FOUND: no map 'home'");
  EXPECT_NONFATAL_FAILURE(EXO_EXPECT_OK(StatusOr<int>(DataLossError("blob missing"))),
                          "is DATA_LOSS: blob missing");
  EXPECT_FATAL_FAILURE(EXO_ASSERT_OK(InvalidArgumentError("bad")), "is INVALID_ARGUMENT: bad");
  EXO_EXPECT_OK(Status::Ok());
  EXO_ASSERT_OK_AND_ASSIGN(const int doubled, DoubledPositive(21));
  EXPECT_EQ(doubled, 42);
}

}  // namespace
}  // namespace exo
