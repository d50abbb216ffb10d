// The Status <-> HTTP mapping that the server and the device client share.
#include "api/http_status.h"

#include <gtest/gtest.h>

namespace exo::api {
namespace {

const StatusCode kEveryCode[] = {StatusCode::kOk,
                                 StatusCode::kInvalidArgument,
                                 StatusCode::kNotFound,
                                 StatusCode::kAlreadyExists,
                                 StatusCode::kFailedPrecondition,
                                 StatusCode::kOutOfRange,
                                 StatusCode::kUnavailable,
                                 StatusCode::kDataLoss,
                                 StatusCode::kInternal,
                                 StatusCode::kUnimplemented,
                                 StatusCode::kPermissionDenied,
                                 StatusCode::kUnauthenticated,
                                 StatusCode::kResourceExhausted,
                                 StatusCode::kAborted,
                                 StatusCode::kDeadlineExceeded};

TEST(HttpStatusTest, EveryCodeHasAStatusThatReadsBackAsACodeOfThatStatus) {
  EXPECT_EQ(HttpStatusFor(StatusCode::kOk), 200);
  EXPECT_EQ(HttpStatusFor(StatusCode::kInvalidArgument), 400);
  EXPECT_EQ(HttpStatusFor(StatusCode::kUnauthenticated), 401);
  EXPECT_EQ(HttpStatusFor(StatusCode::kPermissionDenied), 403);
  EXPECT_EQ(HttpStatusFor(StatusCode::kNotFound), 404);
  EXPECT_EQ(HttpStatusFor(StatusCode::kAlreadyExists), 409);
  EXPECT_EQ(HttpStatusFor(StatusCode::kFailedPrecondition), 412);
  EXPECT_EQ(HttpStatusFor(StatusCode::kResourceExhausted), 429);
  EXPECT_EQ(HttpStatusFor(StatusCode::kInternal), 500);
  EXPECT_EQ(HttpStatusFor(StatusCode::kUnavailable), 503);
  EXPECT_EQ(HttpStatusFor(StatusCode::kDeadlineExceeded), 504);
  for (StatusCode code : kEveryCode) {
    const int http = HttpStatusFor(code);
    EXPECT_TRUE(http >= 200 && http < 600) << StatusCodeName(code);
    // Where two codes share a status, the first of them (see below).
    EXPECT_EQ(HttpStatusFor(StatusCodeForHttp(http)), http) << StatusCodeName(code);
  }
}

TEST(HttpStatusTest, AStatusReadsAsItsFirstCodeAndOtherStatusesAsTheirClass) {
  EXPECT_EQ(StatusCodeForHttp(409), StatusCode::kAlreadyExists);    // Not kAborted.
  EXPECT_EQ(StatusCodeForHttp(500), StatusCode::kInternal);         // Not kDataLoss.
  EXPECT_EQ(StatusCodeForHttp(413), StatusCode::kInvalidArgument);  // The library's own answers.
  EXPECT_EQ(StatusCodeForHttp(431), StatusCode::kInvalidArgument);
  EXPECT_EQ(StatusCodeForHttp(502), StatusCode::kInternal);  // A proxy's.
  EXPECT_EQ(StatusCodeForHttp(404), StatusCode::kNotFound);
  EXPECT_EQ(StatusCodeForHttp(200), StatusCode::kOk);
}

}  // namespace
}  // namespace exo::api
