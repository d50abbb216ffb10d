#include "api/http_status.h"

namespace exo::api {
namespace {

struct CodeStatus {
  StatusCode code;
  int http;
};

// Where two codes share a status, the first is the one it is read back as.
constexpr CodeStatus kTable[] = {
    {StatusCode::kOk, 200},
    {StatusCode::kInvalidArgument, 400},
    {StatusCode::kOutOfRange, 400},
    {StatusCode::kUnauthenticated, 401},
    {StatusCode::kPermissionDenied, 403},
    {StatusCode::kNotFound, 404},
    {StatusCode::kAlreadyExists, 409},
    {StatusCode::kAborted, 409},
    {StatusCode::kFailedPrecondition, 412},
    {StatusCode::kResourceExhausted, 429},
    {StatusCode::kInternal, 500},
    {StatusCode::kDataLoss, 500},
    {StatusCode::kUnimplemented, 501},
    {StatusCode::kUnavailable, 503},
    {StatusCode::kDeadlineExceeded, 504},
};

}  // namespace

int HttpStatusFor(StatusCode code) {
  for (const CodeStatus& entry : kTable) {
    if (entry.code == code) return entry.http;
  }
  return 500;
}

StatusCode StatusCodeForHttp(int http_status) {
  for (const CodeStatus& entry : kTable) {
    if (entry.http == http_status) return entry.code;
  }
  return http_status >= 500 ? StatusCode::kInternal : StatusCode::kInvalidArgument;
}

}  // namespace exo::api
