// The one mapping between Status codes and HTTP statuses, both ways: the server answers an error
// with HttpStatusFor(code) (and an Error body naming the code); the device client reads a status
// back with StatusCodeForHttp (also a proxy's or the HTTP library's own answers, which have no
// Error body).
#ifndef EXO_API_HTTP_STATUS_H_
#define EXO_API_HTTP_STATUS_H_

#include "core/status.h"

namespace exo::api {

int HttpStatusFor(StatusCode code);
// The code a status stands for: the first code that maps to it, else InvalidArgument for other
// 4xx (411 length required, 413 too large, 415 media type, 416 range, 431 headers too large)
// and Internal for other 5xx.
StatusCode StatusCodeForHttp(int http_status);

}  // namespace exo::api

#endif  // EXO_API_HTTP_STATUS_H_
