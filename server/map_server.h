// The map server: HTTP front door for devices, clinicians and merge jobs (DESIGN.md "Server API").
// Bodies are protobuf binary or JSON (protobuf's JSON mapping), chosen by Content-Type / Accept.
// api/openapi.json documents every route (server_test checks it against Routes()); in short:
//   GET  /healthz, /metrics (Prometheus text, admin)
//   GET  /v1/maps, /v1/maps/{id}[?version], .../versions, .../versions/{v}/keyframes|trajectory|
//        graph, .../versions/{a}/diff/{b}, .../rooms, .../rooms/{r}/terrain,
//        .../keyframes/{k}/image
//   POST /v1/maps/{id}/relocalise
//   POST /v1/sessions; GET /v1/sessions/{s}; PUT /v1/sessions/{s}/chunks/{c};
//   POST /v1/sessions/{s}/commit|abort
//   POST /v1/maps/{id}/merges; GET /v1/maps/{id}/jobs, /v1/jobs/{j} (admin; jobs run in the
//   background, one at a time)
// Every route but /healthz needs a bearer token (server/auth.h), checked with the route's access
// rule on the headers, before the body is read; so are the guards against cpp-httplib 0.11.4's
// weaknesses (map_server.cc). Every error is a 4xx/5xx with an Error body naming the problem.
#ifndef EXO_SERVER_MAP_SERVER_H_
#define EXO_SERVER_MAP_SERVER_H_

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "core/status.h"
#include "server/relocaliser_cache.h"
#include "storage/map_store.h"

namespace exo::server {

int DefaultConcurrency();  // std::thread::hardware_concurrency(), at least 1.

struct ServerOptions {
  std::string host = "127.0.0.1";  // Default: loopback only.
  int port = 8080;                 // 0 = let the OS choose (see MapServer::port()).
  // Worker threads. A keep-alive connection holds one while it lasts (up to
  // keep_alive_max_requests), so there must be more than clients connected at once: 8 devices, a
  // few clinicians and uploads, or nginx's upstream keepalive pool. Default: 32.
  int threads = 32;
  size_t max_body_bytes = 32u << 20;  // Largest request body. Default: 32 MiB.
  int read_timeout_s = 10;            // Per-request socket timeouts. Default: 10 s.
  int write_timeout_s = 10;
  int keep_alive_max_requests = 100;
  // Idle keep-alive connections are closed after this. Default: 5 s.
  int keep_alive_timeout_s = 5;
  // A request's line and headers must arrive within this of its first byte and fit in
  // max_head_bytes, else the connection closes (slow or endless headers). Defaults: 10 s, 64 KiB.
  int head_timeout_s = 10;
  size_t max_head_bytes = 64u << 10;
  bool access_log = false;  // One line per request on stderr.
  RelocaliserCacheOptions relocalisation;
  // Relocalisation queries computing at once. Default: the machine's hardware threads.
  int max_concurrent_relocalisations = DefaultConcurrency();
  // Terrain pictures, traversability and accessibility reports computing at once (answers from
  // the response cache do not count). Default: the machine's hardware threads.
  int max_concurrent_renders = DefaultConcurrency();
  size_t response_cache_bytes = 64u << 20;  // Rendered terrain kept. Default: 64 MiB.
  // Requests per second per token, and the burst above it (429 past it). Defaults: 100/s, 200:
  // a device relocalising at 10 Hz and uploading, or a clinician's page of pictures, stay far
  // below; a runaway client does not starve the others.
  double rate_limit_per_s = 100.0;
  double rate_limit_burst = 200.0;
  // A merge job left running this long without progress by a process that died is run again.
  // Default: storage::kJobStaleAfterS (120 s).
  double merge_job_stale_after_s = storage::kJobStaleAfterS;

  Status Validate() const;
};

// Thread-safe. The store must outlive the server.
class MapServer {
 public:
  MapServer(storage::MapStore* store, ServerOptions options);
  ~MapServer();  // Stops the server.
  MapServer(const MapServer&) = delete;
  MapServer& operator=(const MapServer&) = delete;

  // Binds and starts serving on a background thread. Fails with Unavailable naming host:port when
  // the port cannot be bound.
  Status Start();
  // The bound port (after Start).
  int port() const;
  // Blocks until Stop() is called (from another thread or a signal handler's thread).
  void Wait();
  void Stop();

  struct Route {
    std::string method;
    std::string pattern;  // As registered with httplib: segments ([^/]+) are captures.
    bool needs_token = true;
    bool Matches(const std::string& path) const;  // As httplib matches it.
  };
  // Every route the server answers (after Start): api/openapi.json documents exactly these.
  std::vector<Route> Routes() const;

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace exo::server

#endif  // EXO_SERVER_MAP_SERVER_H_
