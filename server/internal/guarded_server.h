// The server's connections, read and written by the project instead of by cpp-httplib 0.11.4.
//
// 0.11.4 keeps a connection open after any answer unless the *request* said `Connection: close`
// (a `Connection: close` on the response does nothing), buffers a request line or header line of
// any length, and lets a client that sends one byte every few seconds hold a worker for as long as
// it likes. GuardedServer replaces only its per-connection loop (the library's virtual
// `process_and_close_socket`); parsing, routing and writing stay the library's:
//  - one stream per connection, so bytes pipelined after a request are never lost;
//  - the request's head (request line and headers) must arrive within `head_timeout_s` of its
//    first byte and fit in `max_head_bytes`, else the stream ends there (the library answers 414
//    or 400) and the connection closes;
//  - a handler that refuses a request without reading its body calls
//    CloseConnectionAfterThisRequest(): the answer goes out and the connection closes, so an
//    unread body can never be taken for the next request (request smuggling); so does a request
//    the library refuses before any handler runs (a malformed request line or header).
// Internal to server/; include it last (see http.h).
#ifndef EXO_SERVER_INTERNAL_GUARDED_SERVER_H_
#define EXO_SERVER_INTERNAL_GUARDED_SERVER_H_

#include <atomic>
#include <cstddef>

// Last: <resolv.h>, which httplib.h includes, defines a macro `_res` that breaks Eigen.
#include <httplib.h>

namespace exo::server::internal {

struct ConnectionLimits {
  size_t max_head_bytes = 64 * 1024;  // Request line and headers (nginx: 1 KiB + 4 x 8 KiB).
  int head_timeout_s = 10;            // From a request's first byte to the end of its headers.
  int read_timeout_s = 5;             // Per read once the head is in (the body).
  int write_timeout_s = 5;
  int keep_alive_timeout_s = 5;  // Idle time between requests.
  int keep_alive_max_requests = 100;
};

// Called on the worker thread between the headers and the body (the pre-routing handler): the
// head limits no longer apply to this request.
void HeadComplete();
// Called on the worker thread by a handler that answers without reading the body: the connection
// closes once the answer is written.
void CloseConnectionAfterThisRequest();

class GuardedServer : public httplib::Server {
 public:
  explicit GuardedServer(ConnectionLimits limits) : limits_(limits) {}

  // stop(), and the connections waiting for their next request end within 50 ms.
  void Shutdown();

 private:
  bool process_and_close_socket(socket_t sock) override;
  // Until the next request's first bytes arrive (true), or the keep-alive time passes, the peer
  // closes or the server stops (false).
  bool WaitForRequest(int fd) const;
  // After a refusal the connection closes: our side first, then the peer's bytes are read for up
  // to 1 s so that the answer is not lost to a reset.
  void LingeringClose(int fd);

  const ConnectionLimits limits_;
  std::atomic<bool> stopping_ = false;
};

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_GUARDED_SERVER_H_
